"""The scenario schema: the frozen dataclasses of one experiment and their validation.

A :class:`Scenario` holds the task (start, goal, duration), the world (free boxes,
:class:`Obstacle`), the disturbances (:class:`Push`), the perception noise (:class:`Perception`)
and the controller parameters (:class:`safewalk.config.ControllerConfig`). Each dataclass checks
its own values in ``__post_init__`` (finite, within plausibility limits) and :class:`Scenario`
the relations between them (unique box names, no box overlapping another or the start, the goal
not inside a box, pushes inside the run, a fixed safety priority naming every box once), so a
scenario built in Python is as valid as one loaded from a file. Errors are
:class:`~safewalk.scenario.errors.ScenarioError` at the key path relative to the dataclass; the
loader places them in the file.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from safewalk.config import ControllerConfig
from safewalk.scenario.binder import did_you_mean
from safewalk.scenario.errors import ScenarioError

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
    "Scenario",
    "Wall",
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
MAX_WALL_THICKNESS_M = 2.0
"""Largest wall thickness [m]."""
MAX_WALL_HEIGHT_M = 5.0
"""Largest wall height [m]."""
MAX_POSITION_NOISE_M = 1.0
MAX_VELOCITY_NOISE_MPS = 10.0
MAX_YAW_NOISE_RAD = math.pi

_OBSTACLE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_SCENARIO_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_GEOMETRY_TOL_M = 1e-9
"""Boxes that merely touch (overlap below this) are allowed: the world places them exactly."""



def _check_finite(path: str, values: Sequence[float], length: int | None = None) -> None:
    if length is not None and len(values) != length:
        raise ScenarioError(f"expected {length} numbers, got {len(values)}", path=(path,))
    for i, value in enumerate(values):
        if not math.isfinite(value):
            raise ScenarioError(f"expected a finite number, got {value!r}", path=(path, i))


def _check_name(name: object) -> None:
    """A box or wall name: letters, digits, ``_`` and ``-``, starting with a letter or ``_``."""
    if not isinstance(name, str) or not _OBSTACLE_NAME.match(name):
        raise ScenarioError(
            "expected a name of letters, digits, '_' or '-' starting with a letter or '_', "
            f"got {name!r}",
            path=("name",),
        )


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
        _check_name(self.name)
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
        return _rectangle_corners(self)

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        """World point → box frame: R(yaw)ᵀ (p − c) [m]."""
        return _to_local(self, x, y)


class _Footprint(Protocol):
    """A yawed rectangle on the floor (a box's or a wall's footprint)."""

    @property
    def position(self) -> tuple[float, float]: ...

    @property
    def size(self) -> tuple[float, float, float]: ...

    @property
    def yaw(self) -> float: ...

    def corners(self) -> list[tuple[float, float]]: ...

    def to_local(self, x: float, y: float) -> tuple[float, float]: ...


@dataclass(frozen=True)
class Wall:
    """A static wall standing on the floor, immovable and known to the controller.

    Attributes:
        name: Label, unique among walls and boxes (results carry it in ``min_h``).
        start: One end of its centre line, x, y [m].
        end: The other end, x, y [m]; at least the thickness away from the start.
        thickness: Full thickness across the centre line [m].
        height: Height above the floor [m].
    """

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = 0.1
    height: float = 1.0

    def __post_init__(self) -> None:
        _check_name(self.name)
        for key in ("start", "end"):
            _check_finite(key, getattr(self, key), 2)
            _check_extent(key, getattr(self, key))
        _check_finite("thickness", (self.thickness,))
        if not 0.0 < self.thickness <= MAX_WALL_THICKNESS_M:
            raise ScenarioError(f"expected a thickness in (0, {MAX_WALL_THICKNESS_M:g}] m, "
                                f"got {self.thickness!r}", path=("thickness",))
        _check_finite("height", (self.height,))
        if not 0.0 < self.height <= MAX_WALL_HEIGHT_M:
            raise ScenarioError(f"expected a height in (0, {MAX_WALL_HEIGHT_M:g}] m, "
                                f"got {self.height!r}", path=("height",))
        if self.length < self.thickness:
            raise ScenarioError(f"expected start and end at least the thickness "
                                f"({self.thickness:g} m) apart, got {self.length:.3g} m",
                                path=("end",))

    @property
    def length(self) -> float:
        """Length of the centre line [m]."""
        return math.dist(self.start, self.end)

    @property
    def position(self) -> tuple[float, float]:
        """Centre of the footprint, x, y [m]."""
        return ((self.start[0] + self.end[0]) / 2.0, (self.start[1] + self.end[1]) / 2.0)

    @property
    def yaw(self) -> float:
        """Direction of the centre line [rad]."""
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])

    @property
    def size(self) -> tuple[float, float, float]:
        """Full extents along its own x (the centre line), y and z [m]."""
        return (self.length, self.thickness, self.height)

    def corners(self) -> list[tuple[float, float]]:
        """Footprint corners in the world frame [m], counter-clockwise."""
        return _rectangle_corners(self)

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        """World point → wall frame (x along the centre line from its middle) [m]."""
        return _to_local(self, x, y)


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
        goal_yaw: The heading to end with at the goal [rad], or None: the goal path's
            (``controller.navigation.turn``).
        obstacles: Free boxes; unique names, no two overlapping, none within
            ``ROBOT_RADIUS_M`` of the start.
        walls: Static walls known to the controller; names unique among walls and boxes, none
            overlapping a box or within ``ROBOT_RADIUS_M`` of the start or the goal.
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
    goal_yaw: float | None = None
    obstacles: tuple[Obstacle, ...] = ()
    walls: tuple[Wall, ...] = ()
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
        if self.goal_yaw is not None:
            _check_yaw("goal_yaw", self.goal_yaw)
        if self.stop_after_goal_s is not None and not (
                math.isfinite(self.stop_after_goal_s) and self.stop_after_goal_s > 0.0):
            raise ScenarioError(f"expected a time > 0 s, got {self.stop_after_goal_s!r}",
                                path=("stop_after_goal_s",))
        self._check_obstacles()
        self._check_walls()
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
                close = did_you_mean(name, names)
                hint = f"; did you mean {close!r}?" if close else ""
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

    def _check_walls(self) -> None:
        """Names unique among walls and boxes; no wall on a box, the start or the goal."""
        names = {o.name: ("obstacles", i) for i, o in enumerate(self.obstacles)}
        for i, wall in enumerate(self.walls):
            key = f"walls[{wall.name}]"
            if wall.name in names:
                raise ScenarioError(
                    f"duplicate name {wall.name!r}; wall and box names must be unique",
                    key=f"{key}.name", path=("walls", i, "name"), related=(names[wall.name],))
            names[wall.name] = ("walls", i)
            for point in ("start", "goal"):
                if _disk_hits_box(wall, getattr(self, point), ROBOT_RADIUS_M):
                    raise ScenarioError(
                        f"wall passes within {ROBOT_RADIUS_M} m of the {point} "
                        f"{list(getattr(self, point))}",
                        key=f"{key}.start", path=("walls", i, "start"), related=((point,),))
            for j, box in enumerate(self.obstacles):
                if _boxes_overlap(wall, box):
                    raise ScenarioError(
                        f"wall overlaps obstacles[{box.name}] (footprints intersect)",
                        key=f"{key}.start", path=("walls", i, "start"),
                        related=(("obstacles", j),))


def _rectangle_corners(shape: _Footprint) -> list[tuple[float, float]]:
    """Corners c + R(yaw) (±sx/2, ±sy/2) of a footprint, counter-clockwise [m]."""
    cos_y, sin_y = math.cos(shape.yaw), math.sin(shape.yaw)
    hx, hy = shape.size[0] / 2.0, shape.size[1] / 2.0
    cx, cy = shape.position
    return [
        (cx + a * hx * cos_y - b * hy * sin_y, cy + a * hx * sin_y + b * hy * cos_y)
        for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1))
    ]


def _to_local(shape: _Footprint, x: float, y: float) -> tuple[float, float]:
    """World point → footprint frame: R(yaw)ᵀ (p − c) [m]."""
    dx, dy = x - shape.position[0], y - shape.position[1]
    cos_y, sin_y = math.cos(shape.yaw), math.sin(shape.yaw)
    return dx * cos_y + dy * sin_y, -dx * sin_y + dy * cos_y


def _boxes_overlap(a: _Footprint, b: _Footprint) -> bool:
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


def _disk_hits_box(box: _Footprint, centre: Sequence[float], radius: float) -> bool:
    """Whether a disk intersects the box footprint: distance to the closest point < radius."""
    lx, ly = box.to_local(centre[0], centre[1])
    gap_x = max(abs(lx) - box.size[0] / 2.0, 0.0)
    gap_y = max(abs(ly) - box.size[1] / 2.0, 0.0)
    return math.hypot(gap_x, gap_y) < radius - _GEOMETRY_TOL_M
