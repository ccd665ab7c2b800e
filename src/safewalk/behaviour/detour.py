"""Detours: notice that the CBF planner is stuck, and give it a route's corner to head for.

The CBF safety planner is local: with the barriers on the way hard (a box beyond the push
capability, the heavier one) it comes to rest in front of them and the episode would time out
there. This stage (``RouteConfig``) takes over the planner's reference when

* **shut**: checked at ``replan_hz``, the boxes not to push (the primary barrier level) close
  the straight way to the goal and the shortest way round them keeps clear of every other box
  (the paper's case, where the way round the heavy box runs through the light one, is left to
  the CBF filter, which pushes the light box aside); or
* **stall**: the planner's speed stayed below ``stall_speed`` for ``stall_time_s`` with the
  goal unreached (a push that does not move the box, a deadlock of the filter).

From then on, at ``replan_hz``, it plans the shortest route to the goal
(``safewalk.safety.route``) round every box's keep-out; if none exists, round the hard ones
only (the others are to be pushed). The planner tracks the route's farthest corner in sight
instead of the goal spline, and its CBF filter still has the last word. With no route even
round the hard boxes the reference holds the planner where it is: the robot stands in front
of the boxes with every barrier positive, and the episode reports ``blocked``.

A new route replaces the followed one only when it is shorter by ``hysteresis`` than the rest of
the followed one from the current position (or when that is no longer clear), so a symmetric
layout does not flip the detour's side at every replan. MuJoCo-free.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.config import RouteConfig
from safewalk.safety.route import Keepouts, Route, path_clear, shortest_route


class DetourReport(NamedTuple):
    """What the detour stage did over an episode.

    Attributes:
        engaged_s: When the detour took over the planner's reference [s], or None.
        trigger: Why: ``"stall"`` (the planner stopped short of the goal) or ``"shut"`` (the
            boxes not to push close the straight way and the way round them touches no
            other box); None if it never did.
        blocked: Whether the last replan found no route (the plan holds in front of the boxes).
        blocked_since_s: Start of the last stretch without a route [s], or None.
        routed_round: Box indices the last route kept clear of (every box, or the hard ones;
            the walls always).
        held_hard: The boxes not to push at the last replan (the primary barrier level).
        replans: Number of route replans.
        waypoints: The last route's corners, goal last, [[x, y], ...] [m].
    """

    engaged_s: float | None
    trigger: str | None
    blocked: bool
    blocked_since_s: float | None
    routed_round: tuple[int, ...]
    held_hard: tuple[int, ...]
    replans: int
    waypoints: tuple[tuple[float, float], ...]


class Detour:
    """When the safety planner is stuck, and the route it then follows.

    Args:
        config: Stall thresholds, replanning rate and route geometry.
        goal: Goal x, y [m].
        goal_tolerance: Distance within which the goal counts as reached [m].
        box_radii: Each box's keep-out radius, its barrier's zero level √(r_i² + ζ_i) [m].
        walls: The known walls' keep-outs, always hard (default: none).
    """

    def __init__(self, config: RouteConfig, goal: NDArray[np.float64], goal_tolerance: float,
                 box_radii: Sequence[float], walls: Keepouts | None = None) -> None:
        self.config = config
        self.goal = np.asarray(goal, float)[:2]
        self.goal_tolerance = goal_tolerance
        self.box_radii = np.asarray(box_radii, float)
        self.walls = walls if walls is not None else Keepouts.disks(np.zeros((0, 2)),
                                                                    np.zeros(0))
        self.engaged_s: float | None = None
        self.trigger: str | None = None
        self._slow_since: float | None = None
        self._next_replan = -math.inf
        self._route: Route | None = None
        self._routed_round: tuple[int, ...] = ()
        self._held_hard: tuple[int, ...] = ()
        self._keepouts = self.walls
        self._blocked_since: float | None = None
        self._replans = 0

    @property
    def blocked(self) -> bool:
        """Whether the last replan found no route to the goal."""
        return self._blocked_since is not None

    def reference(self, t: float, position: NDArray[np.float64],
                  velocity: NDArray[np.float64], centres: NDArray[np.float64],
                  hard: Sequence[int]) -> NDArray[np.float64] | None:
        """The planner's reference this tick, or None to leave it the goal spline.

        The detour takes over when the planner stalls, or, checked at ``replan_hz`` before
        that, when the boxes not to push (and the walls) close the straight way to the goal
        and the shortest way round them keeps clear of every other box (so the paper's case,
        the way round the heavy box through the light one, is left to the CBF filter to push
        through).

        Args:
            t: Time [s].
            position: Planner position φ [m].
            velocity: Planner velocity φ̇ [m/s].
            centres: Perceived box centres (n, ≥2), in box order [m]; their keep-out disks
                are built only on the ticks that check or replan (``replan_hz``).
            hard: The boxes never to be pushed (the primary barrier level).

        Returns:
            The point to head for [m], or None before the detour took over.
        """
        position = np.asarray(position, float)[:2]
        hard = tuple(sorted(set(hard)))
        if self.engaged_s is None:
            trigger = self._trigger(t, position, velocity, centres, hard)
            if trigger is None:
                return None
            self.engaged_s, self.trigger = t, trigger
            self._next_replan = t
        if t >= self._next_replan:
            self._next_replan = t + 1.0 / self.config.replan_hz
            self._replan(t, position, Keepouts.disks(centres, self.box_radii), hard)
        if self._route is None:
            return position
        return self._advance(position)

    def _trigger(self, t: float, position: NDArray[np.float64], velocity: NDArray[np.float64],
                 centres: NDArray[np.float64], hard: tuple[int, ...]) -> str | None:
        """Why the detour takes over now (``"stall"`` or ``"shut"``), or None."""
        if self._stalled(t, position, velocity):
            return "stall"
        if t < self._next_replan:
            return None
        cfg = self.config
        self._next_replan = t + 1.0 / cfg.replan_hz
        boxes = Keepouts.disks(centres, self.box_radii)
        route = shortest_route(position, self.goal, boxes.subset(hard) + self.walls,
                               cfg.clearance, cfg.sides)
        if route is None or route.direct:
            return None  # nothing hard in the way, or no way at all: the planner's call
        soft = boxes.subset([i for i in range(len(boxes)) if i not in hard])
        if not path_clear(np.vstack((position, route.waypoints)), soft, cfg.clearance,
                          cfg.sides):
            return None  # the way round the hard boxes pushes another: leave that to the CBF
        return "shut"

    def _stalled(self, t: float, position: NDArray[np.float64],
                 velocity: NDArray[np.float64]) -> bool:
        if (math.hypot(float(velocity[0]), float(velocity[1])) >= self.config.stall_speed
                or np.linalg.norm(position - self.goal) <= self.goal_tolerance):
            self._slow_since = None
            return False
        if self._slow_since is None:
            self._slow_since = t
        return t - self._slow_since >= self.config.stall_time_s

    def _replan(self, t: float, position: NDArray[np.float64], boxes: Keepouts,
                hard: tuple[int, ...]) -> None:
        cfg = self.config
        self._replans += 1
        self._held_hard = hard
        route = None
        for routed in (tuple(range(len(boxes))), hard):
            keepouts = boxes.subset(routed) + self.walls
            route = shortest_route(position, self.goal, keepouts, cfg.clearance, cfg.sides)
            if route is not None:
                break
        if route is None:
            self._route = None
            if self._blocked_since is None:
                self._blocked_since = t
            return
        self._blocked_since = None
        followed = self._route
        self._keepouts = keepouts
        if followed is not None and routed == self._routed_round:
            rest = np.vstack((position, followed.waypoints))
            if path_clear(rest, keepouts, cfg.clearance, cfg.sides):
                remaining = float(np.sum(np.linalg.norm(np.diff(rest, axis=0), axis=1)))
                if route.length > remaining - cfg.hysteresis:
                    return  # keep the followed route: the new one is not clearly shorter
        self._route = route
        self._routed_round = routed

    def _advance(self, position: NDArray[np.float64]) -> NDArray[np.float64]:
        """The followed route's first corner not yet passed.

        A corner is passed once a later one is in clear sight from here (against the last
        replan's keep-outs): the farthest such corner is the subgoal.
        """
        route = self._route
        assert route is not None  # reference() checked
        cfg = self.config
        waypoints = route.waypoints
        for k in range(len(waypoints) - 1, 0, -1):  # the farthest corner in sight
            if path_clear(np.vstack((position, waypoints[k])), self._keepouts, cfg.clearance,
                          cfg.sides):
                waypoints = waypoints[k:]
                break
        if len(waypoints) != len(route.waypoints):
            rest = np.vstack((position, waypoints))
            self._route = Route(waypoints, float(np.sum(np.linalg.norm(np.diff(rest, axis=0),
                                                                       axis=1))))
        return waypoints[0]

    def report(self) -> DetourReport:
        """The episode's detour record."""
        waypoints = () if self._route is None else tuple(
            (float(x), float(y)) for x, y in self._route.waypoints)
        return DetourReport(self.engaged_s, self.trigger, self.blocked, self._blocked_since,
                            self._routed_round, self._held_hard, self._replans, waypoints)
