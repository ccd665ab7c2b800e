"""Scenarios: the validated description of one experiment (world, task, perception, controller).

A scenario is a TOML file (or a built-in name, one of the files in ``safewalk/scenarios/``) whose
core keys are fixed by DESIGN.md section 6::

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

This module is pure Python (no MuJoCo): the CLI's ``scenario show`` works without a simulator.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import tomli_w
import tomllib

from safewalk.config import ControllerConfig

__all__ = [
    "MAX_BOX_EDGE_M",
    "MAX_BOX_MASS_KG",
    "MAX_DURATION_S",
    "MAX_EXTENT_M",
    "MAX_PUSH_FORCE_N",
    "ROBOT_RADIUS_M",
    "Obstacle",
    "Perception",
    "Push",
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
]

# Plausibility limits. They are far outside what the controller handles; their job is to turn a
# typo (1e30 kg, a goal 1e6 m away) into a named error instead of a NaN deep in the simulation.
ROBOT_RADIUS_M = 0.35
"""Radius of the disk around the start position that no box may intrude on [m]."""
MAX_DURATION_S = 3600.0
"""Longest scenario [s] (at 2 kHz this is 7.2 M control ticks)."""
MAX_EXTENT_M = 100.0
"""Largest |x| or |y| of the start, goal and box positions [m]."""
MAX_BOX_EDGE_M = 5.0
"""Largest box edge length [m]."""
MAX_BOX_MASS_KG = 1000.0
"""Largest box mass [kg]."""
MAX_FRICTION = 2.0
"""Largest box-floor friction coefficient."""
MAX_PUSH_FORCE_N = 5000.0
"""Largest push force magnitude [N]."""
MAX_POSITION_NOISE_M = 1.0
MAX_VELOCITY_NOISE_MPS = 10.0
MAX_YAW_NOISE_RAD = math.pi

_OBSTACLE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_SCENARIO_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_GEOMETRY_TOL_M = 1e-9
"""Boxes that merely touch (overlap below this) are allowed: the world places them exactly."""

KeyPath = tuple[str | int, ...]
"""Internal key path: table keys are str, array items are their int index."""


class ScenarioError(ValueError):
    """A scenario that cannot be loaded: names the source, line, key and what was expected.

    Attributes:
        message: What is wrong and what was expected.
        key: Dotted key as the user writes it (``obstacles[heavy].size``), or None.
        source: File path, ``builtin:NAME`` or ``--set``, or None.
        line: 1-based line in the source file where the key is written, or None.
        path: Internal key path (array items as indices) used to locate the line.
        related: Other key paths a cross-key check involved (the goal for "goal inside a box"),
            so an error caused by a ``--set`` of one of them says so.
    """

    def __init__(
        self,
        message: str,
        *,
        key: str | None = None,
        source: str | None = None,
        line: int | None = None,
        path: KeyPath | None = None,
        related: tuple[KeyPath, ...] = (),
    ) -> None:
        self.message = message
        self.path = path
        self.related = related
        self.key = key if key is not None else (_display_key(path, None) if path else None)
        self.source = source
        self.line = line
        super().__init__(str(self))

    def __reduce__(self) -> tuple[Any, ...]:
        # Keep every attribute across pickling (errors travel back from sweep worker processes).
        return _restore_error, (self.message, self.key, self.source, self.line, self.path,
                                self.related)

    def __str__(self) -> str:
        where = self.source or ""
        if where and self.line is not None:
            where = f"{where}:{self.line}"
        return ": ".join(part for part in (where, self.key, self.message) if part)


def _restore_error(
    message: str, key: str | None, source: str | None, line: int | None,
    path: KeyPath | None, related: tuple[KeyPath, ...],
) -> ScenarioError:
    return ScenarioError(message, key=key, source=source, line=line, path=path, related=related)


# ---------------------------------------------------------------------------------------------
# Value types
# ---------------------------------------------------------------------------------------------


def _check_finite(path: str, values: Sequence[float], length: int | None = None) -> None:
    if length is not None and len(values) != length:
        raise ScenarioError(f"expected {length} numbers, got {len(values)}", path=(path,))
    for i, value in enumerate(values):
        if not math.isfinite(value):
            raise ScenarioError(f"expected a finite number, got {value!r}", path=(path, i))


def _check_yaw(path: str, yaw: float) -> None:
    # One turn either way is plenty; a huge angle is a typo (degrees?) and loses precision.
    if not (math.isfinite(yaw) and abs(yaw) <= 2.0 * math.pi):
        raise ScenarioError(f"expected an angle in [-2π, 2π] rad, got {yaw!r}", path=(path,))


def _check_extent(path: str, xy: Sequence[float]) -> None:
    if max(abs(xy[0]), abs(xy[1])) > MAX_EXTENT_M:
        raise ScenarioError(
            f"expected |x|, |y| <= {MAX_EXTENT_M:g} m, got {list(xy)}", path=(path,)
        )


@dataclass(frozen=True)
class Obstacle:
    """A free rigid box resting on the floor.

    Attributes:
        name: Label for people and results; the controller never reads it. Letters, digits,
            ``_`` and ``-``, starting with a letter or ``_`` (so ``--set obstacles.NAME.KEY``
            can address it).
        position: Centre x, y on the floor [m].
        size: Full edge lengths along the box's x, y, z axes [m].
        mass_kg: Ground-truth mass [kg], hidden from the controller.
        friction: Box-floor Coulomb coefficient μ in [0, 2], known to the controller.
        yaw: Rotation about the vertical axis [rad].
    """

    name: str
    position: tuple[float, float]
    size: tuple[float, float, float]
    mass_kg: float
    friction: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _OBSTACLE_NAME.match(self.name):
            raise ScenarioError(
                "expected a name of letters, digits, '_' or '-' starting with a letter or '_', "
                f"got {self.name!r}",
                path=("name",),
            )
        _check_finite("position", self.position, 2)
        _check_extent("position", self.position)
        _check_finite("size", self.size, 3)
        if not all(0.0 < edge <= MAX_BOX_EDGE_M for edge in self.size):
            raise ScenarioError(
                f"expected 3 edge lengths in (0, {MAX_BOX_EDGE_M:g}] m, got {list(self.size)}",
                path=("size",),
            )
        _check_finite("mass_kg", (self.mass_kg,))
        if not 0.0 < self.mass_kg <= MAX_BOX_MASS_KG:
            raise ScenarioError(
                f"expected a mass in (0, {MAX_BOX_MASS_KG:g}] kg, got {self.mass_kg!r}",
                path=("mass_kg",),
            )
        _check_finite("friction", (self.friction,))
        if not 0.0 <= self.friction <= MAX_FRICTION:
            raise ScenarioError(
                f"expected a friction coefficient in [0, {MAX_FRICTION:g}], got {self.friction!r}",
                path=("friction",),
            )
        _check_yaw("yaw", self.yaw)

    def corners(self) -> list[tuple[float, float]]:
        """Footprint corners in the world frame [m], counter-clockwise.

        Corner = c + R(yaw) (±sx/2, ±sy/2).
        """
        cos_y, sin_y = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        cx, cy = self.position
        return [
            (cx + a * hx * cos_y - b * hy * sin_y, cy + a * hx * sin_y + b * hy * cos_y)
            for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1))
        ]

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        """World point → box frame: R(yaw)ᵀ (p − c) [m]."""
        dx, dy = x - self.position[0], y - self.position[1]
        cos_y, sin_y = math.cos(self.yaw), math.sin(self.yaw)
        return dx * cos_y + dy * sin_y, -dx * sin_y + dy * cos_y


@dataclass(frozen=True)
class Push:
    """A constant external force on the pelvis over a time window.

    Attributes:
        start_s: Start time [s], >= 0.
        duration_s: Length of the window [s], > 0.
        force_n: World-frame force (x, y, z) [N], magnitude at most ``MAX_PUSH_FORCE_N``.
    """

    start_s: float
    duration_s: float
    force_n: tuple[float, float, float]

    def __post_init__(self) -> None:
        _check_finite("start_s", (self.start_s,))
        if self.start_s < 0.0:
            raise ScenarioError(f"expected >= 0 s, got {self.start_s!r}", path=("start_s",))
        _check_finite("duration_s", (self.duration_s,))
        if not self.duration_s > 0.0:
            raise ScenarioError(f"expected > 0 s, got {self.duration_s!r}", path=("duration_s",))
        _check_finite("force_n", self.force_n, 3)
        if math.hypot(*self.force_n) > MAX_PUSH_FORCE_N:
            raise ScenarioError(
                f"expected a force of at most {MAX_PUSH_FORCE_N:g} N, got {list(self.force_n)}",
                path=("force_n",),
            )


@dataclass(frozen=True)
class Perception:
    """Zero-mean Gaussian noise (standard deviations) on the box states the controller sees.

    Attributes:
        position_noise_m: On box x, y [m].
        velocity_noise_mps: On box vx, vy [m/s].
        yaw_noise_rad: On box yaw [rad].
    """

    position_noise_m: float = 0.0
    velocity_noise_mps: float = 0.0
    yaw_noise_rad: float = 0.0

    def __post_init__(self) -> None:
        for key, limit, unit in (
            ("position_noise_m", MAX_POSITION_NOISE_M, "m"),
            ("velocity_noise_mps", MAX_VELOCITY_NOISE_MPS, "m/s"),
            ("yaw_noise_rad", MAX_YAW_NOISE_RAD, "rad"),
        ):
            value = getattr(self, key)
            _check_finite(key, (value,))
            if not 0.0 <= value <= limit:
                raise ScenarioError(
                    f"expected a standard deviation in [0, {limit:.4g}] {unit}, got {value!r}",
                    path=(key,),
                )


@dataclass(frozen=True)
class Scenario:
    """One experiment: task, world, disturbances, perception noise and controller parameters.

    Attributes:
        name: Scenario name (letters, digits, ``_``, ``.``, ``-``), used in result paths.
        duration_s: Simulated time [s], in (0, ``MAX_DURATION_S``].
        start: Pelvis start x, y [m].
        goal: Destination x, y [m]; not inside a box.
        start_yaw: Initial heading [rad]; 0 faces +x.
        obstacles: Free boxes; unique names, no two overlapping, none within
            ``ROBOT_RADIUS_M`` of the start.
        pushes: External forces on the pelvis; each starts before ``duration_s``.
        perception: Noise on the box states the controller sees.
        controller: Every controller gain, rate and limit.
        stop_after_goal_s: End the episode this long after the goal is first reached (the
            status is still decided at the end: the robot must be up); None runs the whole
            ``duration_s``. Sweeps use it to skip standing at the goal [s].
        source: Where it came from (file path or ``builtin:NAME``); not compared.
    """

    name: str
    duration_s: float
    start: tuple[float, float]
    goal: tuple[float, float]
    start_yaw: float = 0.0
    obstacles: tuple[Obstacle, ...] = ()
    pushes: tuple[Push, ...] = ()
    perception: Perception = field(default_factory=Perception)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    stop_after_goal_s: float | None = None
    source: str = field(default="<python>", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _SCENARIO_NAME.match(self.name):
            raise ScenarioError(
                "expected a name of letters, digits, '_', '.' or '-', "
                f"got {self.name!r}",
                path=("name",),
            )
        _check_finite("duration_s", (self.duration_s,))
        if not 0.0 < self.duration_s <= MAX_DURATION_S:
            raise ScenarioError(
                f"expected a duration in (0, {MAX_DURATION_S:g}] s, got {self.duration_s!r}",
                path=("duration_s",),
            )
        for key in ("start", "goal"):
            _check_finite(key, getattr(self, key), 2)
            _check_extent(key, getattr(self, key))
        _check_yaw("start_yaw", self.start_yaw)
        if self.stop_after_goal_s is not None and not (
                math.isfinite(self.stop_after_goal_s) and self.stop_after_goal_s > 0.0):
            raise ScenarioError(f"expected a time > 0 s, got {self.stop_after_goal_s!r}",
                                path=("stop_after_goal_s",))
        self._check_obstacles()
        self._check_priority()
        for i, push in enumerate(self.pushes):
            if push.start_s >= self.duration_s:
                raise ScenarioError(
                    f"starts at {push.start_s:g} s, after the scenario ends "
                    f"(duration_s = {self.duration_s:g})",
                    key=f"pushes[{i}].start_s",
                    path=("pushes", i, "start_s"),
                    related=(("duration_s",),),
                )

    def _check_priority(self) -> None:
        """A fixed safety priority names every obstacle exactly once."""
        priority = self.controller.safety.priority
        if not priority:
            return
        names = [o.name for o in self.obstacles]
        path = ("controller", "safety", "priority")
        for i, name in enumerate(priority):
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ScenarioError(
                    f"names an unknown obstacle {name!r} (obstacles: "
                    f"{', '.join(names) or 'none'}){hint}", path=(*path, i))
            if name in priority[:i]:
                raise ScenarioError(f"names obstacle {name!r} twice", path=(*path, i))
        if len(priority) != len(names):
            missing = [n for n in names if n not in priority]
            raise ScenarioError(f"must name every obstacle; missing {', '.join(missing)}",
                                path=path)

    def _check_obstacles(self) -> None:
        """Unique names; no box overlaps another, the start disk or contains the goal."""
        seen: dict[str, int] = {}
        for i, box in enumerate(self.obstacles):
            key = f"obstacles[{box.name}]"
            if box.name in seen:
                raise ScenarioError(
                    f"duplicate obstacle name {box.name!r} (obstacle {seen[box.name] + 1} and "
                    f"{i + 1}); names must be unique",
                    key=f"{key}.name",
                    path=("obstacles", i, "name"),
                )
            seen[box.name] = i
            if _disk_hits_box(box, self.start, ROBOT_RADIUS_M):
                raise ScenarioError(
                    f"box overlaps the robot's start footprint (a disk of radius "
                    f"{ROBOT_RADIUS_M} m around start = {list(self.start)})",
                    key=f"{key}.position",
                    path=("obstacles", i, "position"),
                    related=(("start",),),
                )
            local = box.to_local(*self.goal)
            if abs(local[0]) < box.size[0] / 2.0 and abs(local[1]) < box.size[1] / 2.0:
                raise ScenarioError(
                    f"the goal {list(self.goal)} is inside this box",
                    key=f"{key}.position",
                    path=("obstacles", i, "position"),
                    related=(("goal",),),
                )
            for j in range(i):
                other = self.obstacles[j]
                if _boxes_overlap(box, other):
                    raise ScenarioError(
                        f"box overlaps obstacles[{other.name}] (footprints intersect)",
                        key=f"{key}.position",
                        path=("obstacles", i, "position"),
                        related=(("obstacles", j),),
                    )


def _boxes_overlap(a: Obstacle, b: Obstacle) -> bool:
    """Exact footprint intersection of two yawed rectangles by the separating-axis theorem.

    Two convex polygons are disjoint iff their projections onto some edge normal are disjoint;
    for rectangles the four edge directions of both suffice.
    """
    corners_a, corners_b = a.corners(), b.corners()
    axes = [(math.cos(box.yaw), math.sin(box.yaw)) for box in (a, b)]
    axes += [(-sin_y, cos_y) for cos_y, sin_y in axes]
    for ux, uy in axes:
        proj_a = [x * ux + y * uy for x, y in corners_a]
        proj_b = [x * ux + y * uy for x, y in corners_b]
        if min(max(proj_a), max(proj_b)) - max(min(proj_a), min(proj_b)) <= _GEOMETRY_TOL_M:
            return False
    return True


def _disk_hits_box(box: Obstacle, centre: Sequence[float], radius: float) -> bool:
    """Whether a disk intersects the box footprint: distance to the closest point < radius."""
    lx, ly = box.to_local(centre[0], centre[1])
    gap_x = max(abs(lx) - box.size[0] / 2.0, 0.0)
    gap_y = max(abs(ly) - box.size[1] / 2.0, 0.0)
    return math.hypot(gap_x, gap_y) < radius - _GEOMETRY_TOL_M


# ---------------------------------------------------------------------------------------------
# Generic table → dataclass builder
# ---------------------------------------------------------------------------------------------


def _describe(value: object) -> str:
    kind = {bool: "a boolean", str: "a string", int: "an integer", float: "a number",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)
    text = repr(value) if not isinstance(value, bool) else str(value).lower()
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({kind})"


def _coerce(tp: Any, value: object, path: KeyPath, default: object) -> object:
    """Check ``value`` against the annotation ``tp`` and convert it (int → float, list → tuple).

    Args:
        tp: Resolved type annotation of the field.
        value: Raw TOML value.
        path: Key path of the value, for the error.
        default: The field's default (a tuple default fixes the length of ``tuple[X, ...]``),
            or ``dataclasses.MISSING``.

    Returns:
        The converted value.

    Raises:
        ScenarioError: Wrong type or length.
    """
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        # TOML has no null, so an optional field is given as its non-None type.
        options = [arg for arg in typing.get_args(tp) if arg is not type(None)]
        if len(options) != 1:
            raise TypeError(f"unsupported field type {tp!r} at {path}")
        return _coerce(options[0], value, path, default)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if not any(type(value) is type(a) and value == a for a in allowed):
            raise ScenarioError(
                f"expected one of {', '.join(repr(a) for a in allowed)}, got {_describe(value)}",
                path=path,
            )
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"expected an array, got {_describe(value)}", path=path)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
            if isinstance(default, tuple) and default and len(value) != len(default):
                raise ScenarioError(
                    f"expected an array of {len(default)} values, got {len(value)}", path=path
                )
        else:
            item_types = list(args)
            if len(value) != len(args):
                noun = "numbers" if all(a is float for a in args) else "values"
                raise ScenarioError(
                    f"expected an array of {len(args)} {noun}, got {_describe(list(value))}",
                    path=path,
                )
        return tuple(
            _coerce(item_tp, item, (*path, i), dataclasses.MISSING)
            for i, (item_tp, item) in enumerate(zip(item_types, value, strict=True))
        )
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"expected a number, got {_describe(value)}", path=path)
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise ScenarioError(f"expected a finite number, got {value!r}", path=path)
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"expected an integer, got {_describe(value)}", path=path)
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            noun = "a boolean (true/false)" if tp is bool else "a string"
            raise ScenarioError(f"expected {noun}, got {_describe(value)}", path=path)
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def _unknown_key_error(key: str, valid: Sequence[str], path: KeyPath) -> ScenarioError:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}?" if close else f"expected one of: {', '.join(valid)}"
    return ScenarioError(f"unknown key; {hint}", path=(*path, key))


def _build(cls: type, raw: object, path: KeyPath, **extra: object) -> Any:
    """Build the dataclass ``cls`` from a TOML table, recursively.

    Unknown keys, missing required keys and wrong types are ScenarioErrors at their key path;
    a ValueError from the dataclass's own ``__post_init__`` becomes one at the key it names.

    Args:
        cls: Dataclass type whose fields are the table's keys.
        raw: The table.
        path: Key path of the table.
        **extra: Fields that are not TOML keys (``source``).

    Returns:
        The constructed instance.
    """
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"expected a table, got {_describe(raw)}", path=path)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name not in extra}
    for key in raw:
        if key not in fields:
            raise _unknown_key_error(str(key), list(fields), path)
    kwargs: dict[str, object] = dict(extra)
    for name, fld in fields.items():
        if name in raw:
            default = fld.default
            if default is dataclasses.MISSING and fld.default_factory is not dataclasses.MISSING:
                default = fld.default_factory()
            kwargs[name] = _coerce(hints[name], raw[name], (*path, name), default)
        elif fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
            raise ScenarioError("missing required key", path=(*path, name))
    try:
        return cls(**kwargs)
    except ScenarioError as err:
        raise ScenarioError(
            err.message,
            path=(*path, *(err.path or ())),
            related=tuple((*path, *rel) for rel in err.related),
        ) from None
    except ValueError as err:
        raise _from_value_error(str(err), path) from None


def _from_value_error(message: str, path: KeyPath) -> ScenarioError:
    """A config ``__post_init__`` message such as ``controller.hlip.t_ssp must be > 0`` → error.

    When the message starts with a dotted key inside ``path``, the error is placed at that key
    (so the line can be found) and the key is not repeated in the message.
    """
    prefix = tuple(p for p in path if isinstance(p, str))
    match = re.match(r"\s*([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)\s*(.*)", message, re.DOTALL)
    if match and tuple(match.group(1).split("."))[: len(prefix)] == prefix and match.group(2):
        return ScenarioError(match.group(2), path=tuple(match.group(1).split(".")))
    return ScenarioError(message, path=path)


# ---------------------------------------------------------------------------------------------
# Sources, overrides and error location
# ---------------------------------------------------------------------------------------------


def _scenario_dir() -> Any:
    return resources.files("safewalk").joinpath("scenarios")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (the ``.toml`` files shipped in ``safewalk/scenarios``)."""
    return sorted(
        entry.name.removesuffix(".toml")
        for entry in _scenario_dir().iterdir()
        if entry.name.endswith(".toml")
    )


def looks_like_path(name_or_path: str) -> bool:
    """Whether a SCENARIO argument is a file path (ends in ``.toml`` or has a separator)."""
    return name_or_path.endswith(".toml") or "/" in name_or_path or "\\" in name_or_path


def _read_source(name_or_path: str) -> tuple[str, str]:
    """Return (source label, TOML text) for a built-in name or a file path."""
    if not looks_like_path(name_or_path):
        names = builtin_names()
        if name_or_path not in names:
            raise ScenarioError(
                f"unknown scenario {name_or_path!r}; built-in scenarios: {', '.join(names)} "
                "(or give a path to a .toml file)"
            )
        text = _scenario_dir().joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        return f"builtin:{name_or_path}", text
    path = Path(name_or_path)
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "not found"
        raise ScenarioError(f"scenario file {what}: {path}")
    try:
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"cannot read scenario file {path}: {err}") from None


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        # tomllib's message ends with "(at line L, column C)": move the line into the prefix.
        message = str(err)
        match = re.search(r"\(at line (\d+), column (\d+)\)$", message)
        line = int(match.group(1)) if match else None
        if match:
            message = f"{message[: match.start()].rstrip()} (column {match.group(2)})"
        raise ScenarioError(f"invalid TOML: {message}", source=source, line=line) from None


def _parse_value(text: str) -> object:
    """A ``--set`` value: any TOML value, or else the text itself as a bare string."""
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    if set(parsed) != {"v"}:
        return text
    return parsed["v"]


def _array_item(items: list, part: str, where: str) -> int:
    """Index of an array-of-tables item addressed by its ``name`` or by its index."""
    for i, item in enumerate(items):
        if isinstance(item, Mapping) and item.get("name") == part:
            return i
    if part.isdigit() and int(part) < len(items):
        return int(part)
    names = [str(item["name"]) for item in items if isinstance(item, Mapping) and "name" in item]
    known = f"names: {', '.join(names)}" if names else f"{len(items)} item(s), indices from 0"
    raise ScenarioError(f"no item {part!r} in {where} ({known})")


def _apply_override(raw: dict[str, Any], text: str) -> KeyPath:
    """Apply one ``KEY=VALUE`` to the raw table in place; returns the key path it set.

    Dotted keys walk into tables (created when missing, so ``controller.hlip.t_ssp`` works on a
    file without a ``[controller]`` table) and into arrays of tables by item name or index
    (``obstacles.heavy.mass_kg``, ``pushes.0.force_n``).
    """
    key, sep, value_text = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or not all(parts):
        raise ScenarioError(f"expected KEY=VALUE (e.g. goal=[2.0,1.5]), got {text!r}",
                            source="--set")
    value = _parse_value(value_text.strip())
    node: Any = raw
    path: list[str | int] = []
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = _display_key(tuple(path), raw) or "the scenario"
        if isinstance(node, list):
            try:
                index = _array_item(node, part, where)
            except ScenarioError as err:
                raise ScenarioError(f"{text!r}: {err.message}", source="--set") from None
            path.append(index)
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            path.append(part)
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(
                f"{text!r}: {where} is {_describe(node)}, not a table", source="--set"
            )
    return tuple(path)


def _display_key(path: KeyPath | None, raw: object) -> str:
    """User-facing dotted key: array items shown by name where they have one, ``[i]`` else."""
    out = ""
    node = raw
    for part in path or ():
        if isinstance(part, int):
            item = node[part] if isinstance(node, list) and 0 <= part < len(node) else None
            name = item.get("name") if isinstance(item, Mapping) else None
            out += f"[{name}]" if isinstance(name, str) and name else f"[{part}]"
            node = item
        else:
            out += f".{part}" if out else part
            node = node.get(part) if isinstance(node, Mapping) else None
    return out


_HEADER = re.compile(r"""^\s*(\[\[?)\s*([A-Za-z0-9_\-. "']+?)\s*\]\]?\s*(#.*)?$""")
_KEY_PART = r"""(?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*')"""
_KEY = re.compile(rf"^\s*({_KEY_PART}(?:\s*\.\s*{_KEY_PART})*)\s*=")


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


def _key_lines(text: str) -> dict[tuple[str, ...], int]:
    """Best-effort map from key path (array items as their index) to the line defining it.

    A small line scanner, not a TOML parser: it reads table headers and ``key =`` lines, which
    is all the scenario files use; anything it misses just gets no line number.
    """
    lines: dict[tuple[str, ...], int] = {}
    table: tuple[str, ...] = ()
    counts: dict[tuple[str, ...], int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            name = _split_key(header.group(2))
            if header.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = (*name, str(counts[name]))
            else:
                table = name
            lines.setdefault(table, number)
            continue
        key = _KEY.match(line)
        if key:
            lines.setdefault((*table, *_split_key(key.group(1))), number)
    return lines


def _locate(
    err: ScenarioError, raw: dict[str, Any], text: str, source: str,
    overrides: Sequence[tuple[KeyPath, str]],
) -> ScenarioError:
    """Attach source, line and display key to an error raised while building ``raw``."""
    if err.source is not None or err.path is None:
        return ScenarioError(err.message, key=err.key, source=err.source or source, line=err.line)
    path = err.path
    key = _display_key(path, raw)

    def touches(set_path: KeyPath, target: KeyPath) -> bool:
        n = min(len(set_path), len(target))
        return set_path[:n] == target[:n]

    notes = [text_ for set_path, text_ in overrides
             if any(touches(set_path, target) for target in (path, *err.related))]
    message = err.message + "".join(f" (from --set {note})" for note in notes)
    if any(touches(set_path, path) for set_path, _ in overrides):
        return ScenarioError(message, key=key, source=source)
    lines = _key_lines(text)
    wanted = tuple(str(p) for p in path)
    line = next((lines[wanted[:n]] for n in range(len(wanted), 0, -1) if wanted[:n] in lines),
                None)
    return ScenarioError(message, key=key, source=source, line=line)


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------


def scenario_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", overrides: Sequence[str] = ()
) -> Scenario:
    """Validate a scenario given as a table (the parsed TOML document).

    Args:
        data: The table; it is not modified.
        source: Label used in error messages and stored as ``Scenario.source``.
        overrides: ``KEY=VALUE`` strings applied in order before validation.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: The first problem found.
    """
    return _load(_deepcopy(data), "", source, overrides)


def load_scenario(name_or_path: str, overrides: Sequence[str] = ()) -> Scenario:
    """Load and validate a built-in scenario or a TOML file, with ``--set`` overrides.

    ``name_or_path`` is a path when it ends in ``.toml`` or contains a path separator, and a
    built-in name otherwise (see :func:`builtin_names`).

    Args:
        name_or_path: Built-in name (``paper``) or path to a TOML file.
        overrides: ``KEY=VALUE`` strings, applied in order to the raw table before validation.
            VALUE is parsed as TOML (``goal=[2.0,1.5]``, ``duration_s=10``); text that is not
            valid TOML is taken as a string (``name=foo``). Dotted keys reach into tables and
            into obstacles by name (``obstacles.heavy.mass_kg=20``) and pushes by index.

    Returns:
        The validated scenario, with ``source`` set to the file path or ``builtin:NAME``.

    Raises:
        ScenarioError: Unknown name, missing file, TOML syntax error or invalid value; the
            message names the source, line, key and what was expected.
    """
    source, text = _read_source(name_or_path)
    return _load(_parse_toml(text, source), text, source, overrides)


def _load(raw: dict[str, Any], text: str, source: str, overrides: Sequence[str]) -> Scenario:
    applied = []
    for override in overrides:
        applied.append((_apply_override(raw, override), override))
    try:
        return _build(Scenario, raw, (), source=source)
    except ScenarioError as err:
        raise _locate(err, raw, text, source, applied) from None


def _deepcopy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _deepcopy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_deepcopy(v) for v in value]
    return value


def _plain(value: Any) -> Any:
    """Dataclasses → dicts, tuples → lists (JSON/TOML-ready); None fields are left out.

    TOML has no null, and the loader reads a missing optional key as None.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The resolved scenario as a JSON-ready dict (every controller default included).

    ``scenario_from_dict`` of this dict without its ``source`` key gives an equal scenario.
    """
    return _plain(scenario)


_MULTILINE_ARRAY = re.compile(r"\[\n((?: {4}[^\n\[\]{}]*,\n)+)\]")


def scenario_to_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML: loading the text gives an equal scenario.

    Empty ``obstacles``/``pushes`` arrays are left out (they are the defaults). tomli_w writes
    every array one item per line; arrays of scalars are joined back onto one line, which is
    the same TOML value.
    """
    data = scenario_to_dict(scenario)
    data.pop("source")
    for key in ("obstacles", "pushes"):
        if not data[key]:
            del data[key]
    body = tomli_w.dumps(data)
    body = _MULTILINE_ARRAY.sub(
        lambda m: "[" + ", ".join(item.strip()[:-1] for item in m.group(1).splitlines()) + "]",
        body,
    )
    return f"# safewalk scenario {scenario.name!r}, resolved from {scenario.source}\n{body}"
