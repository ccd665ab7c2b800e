"""Scenarios: the validated description of one experiment (world, task, perception, controller).

A scenario is a TOML file (or a built-in name, one of the files in ``safewalk/scenarios/``)::

    name = "paper"
    duration_s = 25.0
    start = [0.0, 0.0]        # pelvis x, y [m]; the robot faces +x rotated by start_yaw
    goal = [3.2, 0.0]         # [m]
    [[obstacles]]             # free boxes resting on the floor
    name = "heavy"
    position = [1.0, -0.4]    # centre x, y [m]
    size = [0.3, 0.3, 0.3]    # full edge lengths x, y, z [m]
    mass_kg = 15.0            # ground truth, hidden from the controller
    friction = 0.5            # box-floor Coulomb coefficient, known to the controller
    [[walls]]                 # static walls, known to the controller
    name = "left"
    start = [-0.5, 0.9]       # one end of the centre line x, y [m]
    end = [4.0, 0.9]
    thickness = 0.1           # [m], optional
    height = 1.0              # [m], optional
    [[pushes]]                # external force on the pelvis
    start_s = 4.0
    duration_s = 0.2
    force_n = [0.0, 60.0, 0.0]
    [perception]              # noise on the box pose/twist the controller sees
    [controller]              # every field of safewalk.config.ControllerConfig, all defaulted

Loading is strict: every key is type-checked, unknown keys are errors with a "did you mean" hint,
and every problem is one :class:`ScenarioError` naming the source, the line where it can be found,
the dotted key (``obstacles[heavy].size``, ``controller.hlip.t_ssp``) and what was expected.
``--set KEY=VALUE`` overrides are applied to the raw TOML table before validation, so cross-key
checks (box overlap, goal inside a box) see the final values.

The ``[controller]`` table is validated generically against the dataclasses of
:mod:`safewalk.config`, so a field added there is a valid scenario key with no change here.

Modules, one job each: :mod:`~safewalk.scenario.schema` (the dataclasses and their checks),
:mod:`~safewalk.scenario.binder` (TOML table → dataclass), :mod:`~safewalk.scenario.overrides`
(``--set`` and error lines), :mod:`~safewalk.scenario.loader` (sources and the public loaders),
:mod:`~safewalk.scenario.writer` (dict and TOML output) and
:mod:`~safewalk.scenario.randomize` (a sweep's ``[randomize]`` table, read by the same loader).

This package is pure Python (no MuJoCo): the CLI's ``scenario show`` works without a simulator.
"""

from safewalk.scenario.errors import ScenarioError
from safewalk.scenario.loader import (
    builtin_names,
    load_scenario,
    looks_like_path,
    scenario_from_dict,
)
from safewalk.scenario.randomize import Randomization, load_sweep_scenario
from safewalk.scenario.schema import (
    MAX_BOX_EDGE_M,
    MAX_BOX_MASS_KG,
    MAX_DURATION_S,
    MAX_EXTENT_M,
    MAX_FRICTION,
    MAX_POSITION_NOISE_M,
    MAX_PUSH_FORCE_N,
    MAX_VELOCITY_NOISE_MPS,
    MAX_YAW_NOISE_RAD,
    ROBOT_RADIUS_M,
    Obstacle,
    Perception,
    Push,
    Scenario,
    Wall,
)
from safewalk.scenario.writer import scenario_to_dict, scenario_to_toml

__all__ = [
    "MAX_BOX_EDGE_M",
    "MAX_BOX_MASS_KG",
    "MAX_DURATION_S",
    "MAX_EXTENT_M",
    "MAX_FRICTION",
    "MAX_POSITION_NOISE_M",
    "MAX_PUSH_FORCE_N",
    "MAX_VELOCITY_NOISE_MPS",
    "MAX_YAW_NOISE_RAD",
    "ROBOT_RADIUS_M",
    "Obstacle",
    "Perception",
    "Push",
    "Randomization",
    "Scenario",
    "ScenarioError",
    "Wall",
    "builtin_names",
    "load_scenario",
    "load_sweep_scenario",
    "looks_like_path",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
]
