"""The package's layers, guarded: import direction, no cycles, no ground truth in the controller,
and modules and classes of a size that does one job.

Every import counts, at module level, inside functions (lazy) and under ``TYPE_CHECKING``.
"""

import ast
import copy
import pathlib
from collections import defaultdict

import mujoco
import pytest

from safewalk.control.factory import build_controller
from safewalk.methods import METHODS
from safewalk.scenario import load_scenario
from safewalk.world.scene import BoxSpec, build_scene

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "safewalk"

# numpy/scipy-only layers, testable in microseconds: never MuJoCo, never a layer above them.
MATH_LAYERS = ("safewalk.gait", "safewalk.safety", "safewalk.estimation", "safewalk.wbc")
# Also MuJoCo-free: the behaviour stage and the small shared modules everything may use.
MUJOCO_FREE = (*MATH_LAYERS, "safewalk.behaviour", "safewalk.biped", "safewalk.config",
               "safewalk.faults", "safewalk.geometry", "safewalk.methods", "safewalk.ranges",
               "safewalk.percepts")
ABOVE_MATH = ("safewalk.control", "safewalk.robots", "safewalk.runner", "safewalk.world",
              "safewalk.analysis", "safewalk.experiments", "safewalk.cli")
# The controller side: what runs in the loop, and what builds it.
CONTROLLER_SIDE = ("safewalk.control", "safewalk.behaviour", "safewalk.gait",
                   "safewalk.estimation", "safewalk.wbc", "safewalk.safety", "safewalk.robots",
                   "safewalk.world.perception")
# What only metrics and tests may read: the simulator's contact forces and the boxes' masses.
GROUND_TRUTH_NAMES = {"efc_force", "cfrc_ext", "cfrc_int", "mj_contactForce", "contact",
                      "body_mass", "qfrc_constraint"}
MAX_MODULE_LINES = 650
MAX_CLASS_LINES = 300


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str) -> set[str]:
    """Every module ``name`` imports (submodules resolved), wherever the import stands."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.add(sub if sub in MODULES else base)
    return out


GRAPH = {name: imports_of(name) for name in MODULES}


def within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


@pytest.mark.parametrize("name", [n for n in MODULES if within(n, MUJOCO_FREE)])
def test_mujoco_free_layers_import_neither_mujoco_nor_a_layer_above(name):
    bad = {m for m in GRAPH[name] if m == "mujoco" or m.startswith("mujoco.")
           or within(m, ABOVE_MATH)}
    assert not bad, f"{name} imports {sorted(bad)}"


@pytest.mark.parametrize("name", [n for n in MODULES if within(n, MATH_LAYERS)])
def test_math_layers_do_not_import_the_behaviour_stage(name):
    assert not {m for m in GRAPH[name] if within(m, ("safewalk.behaviour",))}


def test_the_runner_imports_nothing_from_the_offline_studies():
    for name in MODULES:
        if within(name, ("safewalk.runner",)):
            bad = {m for m in GRAPH[name] if within(m, ("safewalk.analysis",
                                                        "safewalk.experiments"))}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_no_import_cycles():
    graph = {n: {m for m in deps if m in MODULES and m != n} for n, deps in GRAPH.items()}
    state: dict[str, int] = defaultdict(int)  # 0 new, 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state[nxt] == 1:
                cycle = [*stack[stack.index(nxt):], nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if state[nxt] == 0:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if state[node] == 0:
            visit(node)


@pytest.mark.parametrize("name", [n for n in MODULES if within(n, CONTROLLER_SIDE)])
def test_the_controller_side_reads_no_ground_truth(name):
    assert "safewalk.world.truth" not in GRAPH[name]
    assert "safewalk.world.contacts" not in GRAPH[name]
    tree = ast.parse(MODULES[name].read_text())
    used = {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    used |= {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    assert not used & GROUND_TRUTH_NAMES, f"{name} reads {sorted(used & GROUND_TRUTH_NAMES)}"


class MassHidden:
    """An obstacle whose mass cannot be read: everything else is the real obstacle's."""

    def __init__(self, obstacle):
        self._obstacle = obstacle

    def __getattr__(self, key):
        if key == "mass_kg":
            raise AssertionError("the controller read a box mass")
        return getattr(self._obstacle, key)


def test_the_controller_never_reads_a_box_mass():
    # The world is built with the true masses; the controller from a scenario that hides them.
    scenario = load_scenario("paper")
    scene = build_scene([BoxSpec.from_obstacle(o) for o in scenario.obstacles])
    hidden = copy.copy(scenario)
    object.__setattr__(hidden, "obstacles", tuple(MassHidden(o) for o in scenario.obstacles))
    controller = build_controller(scene, hidden, METHODS["cbf-dob"])
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.home_qpos(scenario.start, scenario.start_yaw)
    mujoco.mj_forward(scene.model, data)
    mujoco.mj_step1(scene.model, data)
    controller.reset(data)
    for _ in range(4000 // controller.control_every):  # 2 s: shift, steps, probing begins
        controller.tick(data)
        mujoco.mj_step2(scene.model, data)
        mujoco.mj_step(scene.model, data, controller.control_every - 1)
        controller.read_motors(data)
        mujoco.mj_step1(scene.model, data)
    assert controller.record.probing and controller.record.command.source == "probe"


def test_the_guard_would_trip():
    # The checks above are not vacuous: the runner does read the ground truth.
    assert "safewalk.world.truth" in GRAPH["safewalk.runner.metrics"]
    assert "mujoco" in GRAPH["safewalk.robots.cassie.biped"]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_and_classes_do_one_job(name):
    text = MODULES[name].read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES, f"{name} is over {MAX_MODULE_LINES} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef):
            size = node.end_lineno - node.lineno + 1
            assert size <= MAX_CLASS_LINES, f"{name}.{node.name} has {size} lines"
