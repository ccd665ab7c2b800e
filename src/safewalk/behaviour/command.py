"""Where to walk: probing first (if any), then the goal, through the CBF safety planner (if any).

The behaviour stage turns the task into a velocity command for the stepping law, every behaviour
tick (``controller.rates.behaviour_hz``; the control ticks in between hold it), in the heading
frame:

* **probe** (the safety methods, with boxes): walk to a standoff in front of each box and kick
  it (``safewalk.behaviour.probe``); the kick reaches the gait as a `KickRequest`.
* **goal**: the navigator's spline reference and P law toward the goal
  (``safewalk.behaviour.navigation``).
* **safety**: once probing is over, the CBF safety planner (``safewalk.safety.planner``, at its
  own rate, its command held in between) filters the goal reference, its barriers ordered by
  the estimated masses; the navigator's speed and rate limits still apply to its command.
  Should it stall in front of boxes it may not push, the detour (``safewalk.behaviour.detour``)
  hands it a route's corners instead of the goal spline.

MuJoCo-free: the boxes come from a ``perceive`` callable, the barrier order from the caller.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.behaviour.detour import Detour
from safewalk.behaviour.heading import FACING_TOLERANCE, facing_error, path_heading
from safewalk.behaviour.navigation import Navigator
from safewalk.behaviour.probe import ProbePlanner, ProbeTarget
from safewalk.config import NavigationConfig, ProbeConfig
from safewalk.faults import require_finite
from safewalk.gait.scheduler import KickRequest
from safewalk.geometry import HeadingFrame
from safewalk.percepts import BoxView
from safewalk.safety.planner import PlannerStep, SafetyPlanner

Perceive = Callable[[], BoxView]
"""Perceives the boxes now (each call is one observation, noise included)."""
ForwardCap = Callable[[NDArray[np.float64]], float]
"""Largest speed along the heading for a plan at a position x, y [m] → [m/s]."""


class VelocityCommand(NamedTuple):
    """The behaviour's output of one behaviour tick.

    Attributes:
        velocity: Desired velocity, heading frame (sagittal, lateral) (2,) [m/s].
        source: ``"goal"``, ``"probe"`` or ``"safety"``.
        safety: The safety planner's latest record (held between its ticks), or None.
        probe: The probe's target this tick, or None when the probe did not run.
        boxes: The boxes the probe perceived this tick, or None.
        kick: The kick the next swing should make, or None.
        heading: The heading to face [rad] (the gait turns towards it step by step), or None
            to keep the heading.
    """

    velocity: NDArray[np.float64]
    source: str
    safety: PlannerStep | None
    probe: ProbeTarget | None
    boxes: BoxView | None
    kick: KickRequest | None
    heading: float | None = None


REST = VelocityCommand(np.zeros(2), "goal", None, None, None, None)
"""The command before the first walking tick: stand still."""


class Behaviour:
    """Probing, goal navigation and the safety planner, scheduled into one command.

    One command per behaviour tick (``controller.rates.behaviour_hz``).

    Args:
        goal: Goal x, y [m].
        frame: The heading frame.
        navigator_config: Goal navigation gains and limits (``Navigator``).
        probe: The probing state machine, or None.
        probe_config: Probing parameters (the kick's reach and height), with ``probe``.
        safety: The CBF safety planner, or None.
        safety_every: Behaviour ticks per safety-planner tick.
        n_boxes: Number of boxes.
        priority: The barrier order, highest priority first (the estimated masses'), asked
            at each safety-planner tick; None: the boxes' index order.
        hard: The boxes that must not be pushed whatever their rank (beyond the push
            capability), asked at each safety-planner tick; None: none.
        detour: Takes over the safety planner's reference when it stalls, or None.
        goal_yaw: The heading to end with at the goal [rad], or None (the path's).
    """

    def __init__(self, goal: NDArray[np.float64], frame: HeadingFrame,
                 navigator_config: NavigationConfig, probe: ProbePlanner | None,
                 probe_config: ProbeConfig, safety: SafetyPlanner | None, safety_every: int,
                 n_boxes: int, priority: Callable[[], Sequence[int]] | None = None,
                 hard: Callable[[], Sequence[int]] | None = None,
                 detour: Detour | None = None, goal_yaw: float | None = None) -> None:
        self.goal = np.asarray(goal, float)
        self.goal_yaw = goal_yaw
        self.frame = frame
        # Whether the heading follows the goal path: only in plain goal navigation, since
        # probing, the safety planner and the foot lanes are laid out in the start heading.
        self.faces_path = navigator_config.turn and probe is None and safety is None
        self._path_heading = frame.yaw
        self._aligning = False  # turning in place towards the path before setting off
        self._navigator_config = navigator_config
        self.navigator: Navigator | None = None
        self.probe = probe
        self._probe_config = probe_config
        self.safety = safety
        self._safety_every = safety_every
        self._n_boxes = n_boxes
        self._priority = priority
        self._hard = hard
        self.detour = detour
        self._safety_active = False
        self._safety_ticks = 0
        self._safety_step: PlannerStep | None = None
        self._steps_seen = 0
        self._last = REST
        self.probe_done_time: float | None = None

    @property
    def probing(self) -> bool:
        """Whether probing is under way (it is over, or there is none, otherwise)."""
        return self.probe is not None and not self.probe.done

    def at_rest(self, t: float, pelvis: NDArray[np.float64], slack: float = 1.0) -> bool:
        """Whether the robot has nowhere to go: it may stand still.

        Probing is over (or there is none), and either the detour found no route (the plan
        holds at a safe standoff) or the goal reference has ended with the pelvis within
        ``slack`` × the goal tolerance of the goal.

        Args:
            t: Time [s].
            pelvis: Pelvis x, y [m].
            slack: Scale on the goal tolerance (> 1: the hysteresis of a robot already
                standing).
        """
        if self.probing or self.navigator is None:
            return False
        if self.detour is not None and self.detour.blocked:
            return True
        if self.faces_path and facing_error(self.frame.yaw,
                                         self.heading_target(pelvis)) > FACING_TOLERANCE:
            return False
        navigator = self.navigator
        return bool(t >= navigator.start_time + navigator.duration and np.hypot(
            *(self.goal - pelvis[:2])) <= slack * self._navigator_config.goal_tolerance)

    def reset(self, start_time: float, pelvis: NDArray[np.float64]) -> None:
        """The goal reference leaves the pelvis position at ``start_time`` [s]."""
        cfg = self._navigator_config
        self.navigator = Navigator(np.array(pelvis, float), self.goal, cfg,
                                   start_time=start_time)
        self._last = REST
        self._path_heading = path_heading(pelvis, self.goal, self.frame.yaw, cfg.turn_min_distance)
        self._aligning = self.faces_path and facing_error(self.frame.yaw,
                                                       self._path_heading) > cfg.turn_in_place

    def heading_target(self, pelvis: NDArray[np.float64]) -> float:
        """The heading to face [rad]: the path's, and ``goal_yaw`` near the goal.

        Near the goal means within ``turn_min_distance`` of it (``safewalk.behaviour.heading``).
        """
        if self.goal_yaw is not None and np.hypot(*(self.goal - pelvis[:2])) < max(
                self._navigator_config.turn_min_distance, self._navigator_config.goal_tolerance):
            return self.goal_yaw
        return self._path_heading

    def kick_finished(self) -> None:
        """The kicking swing landed."""
        if self.probe is not None:
            self.probe.kick_finished()

    def command(self, t: float, pelvis: NDArray[np.float64], step_count: int,
                perceive: Perceive, forward_cap: ForwardCap | None = None) -> VelocityCommand:
        """This tick's command.

        Args:
            t: Time [s].
            pelvis: Pelvis x, y [m].
            step_count: Steps completed so far (the probe counts steps at a standoff).
            perceive: Perceives the boxes (called only when a stage needs them).
            forward_cap: Bounds the safety planner's speed along the heading at its planned
                position (the footholds' clear path), or None.

        Returns:
            The command.

        Raises:
            ControlFault: The safety planner's command is not finite (layer ``safety``).
        """
        if self.probe is None or self.probe.done:
            command = self._toward_goal(t, pelvis, perceive, forward_cap=forward_cap)
        else:
            command = self._probing(t, pelvis, step_count, perceive)
        self._last = command
        return command

    def _toward_goal(self, t: float, pelvis: NDArray[np.float64], perceive: Perceive,
                     probe: ProbeTarget | None = None, boxes: BoxView | None = None,
                     forward_cap: ForwardCap | None = None) -> VelocityCommand:
        if self.safety is not None:
            velocity = self._safe_velocity(t, pelvis, perceive, forward_cap)
            return VelocityCommand(velocity, "safety", self._safety_step, probe, boxes, None)
        navigator = self.navigator
        assert navigator is not None  # built by reset()
        if not self.faces_path:
            velocity = navigator.desired_velocity(t, pelvis, self.frame)
            return VelocityCommand(velocity, "goal", None, probe, boxes, None)
        heading = self.heading_target(pelvis)
        if self._aligning:
            if facing_error(self.frame.yaw, heading) > FACING_TOLERANCE:
                # Turning in place: hold the start until the heading faces the path.
                velocity = navigator.velocity_toward(t, pelvis, self.frame, navigator.start)
                return VelocityCommand(velocity, "goal", None, probe, boxes, None, heading)
            self._aligning = False
            navigator.restart(t, pelvis)
        velocity = navigator.desired_velocity(t, pelvis, self.frame)
        return VelocityCommand(velocity, "goal", None, probe, boxes, None, heading)

    def _probing(self, t: float, pelvis: NDArray[np.float64], step_count: int,
                 perceive: Perceive) -> VelocityCommand:
        assert self.probe is not None and self.navigator is not None  # command() checked the probe
        boxes = perceive()
        stepped = step_count != self._steps_seen
        self._steps_seen = step_count
        target = self.probe.update(pelvis, boxes.positions, boxes.half_depths, stepped)
        if target.phase == "done":
            self.probe_done_time = t
            self.navigator.restart(t, pelvis)
            return self._toward_goal(t, pelvis, perceive, target, boxes)
        assert target.goal is not None  # probing is not over
        velocity = self.navigator.velocity_toward(t, pelvis, self.frame, target.goal)
        kick = None
        if target.kick_leg is not None:
            assert target.box is not None and target.kick_target is not None  # set with the leg
            cfg = self._probe_config
            cap = cfg.max_reach * (1.0 + cfg.repoke_reach_gain * self.probe.poke_count(target.box))
            kick = KickRequest(target.kick_leg, target.kick_target, cap, cfg.kick_apex_height)
        return VelocityCommand(velocity, "probe", self._safety_step, target, boxes, kick)

    def _safe_velocity(self, t: float, pelvis: NDArray[np.float64], perceive: Perceive,
                       forward_cap: ForwardCap | None = None) -> NDArray[np.float64]:
        """Heading-frame velocity command from the CBF safety planner (at its own rate).

        The planner starts at the pelvis with the last command as its velocity; between its
        ticks its last command is held. Its reference is the goal spline, or, once it stalled,
        the detour's (``safewalk.behaviour.detour``). The command passes through the
        navigator's speed and rate limits like any other.
        """
        safety, navigator = self.safety, self.navigator
        assert safety is not None and navigator is not None  # _toward_goal checked the planner
        if not self._safety_active:
            self._safety_active = True
            self._safety_ticks = 0
            safety.reset(pelvis, self.frame.to_world(self._last.velocity))
        if self._safety_ticks % self._safety_every == 0:
            boxes = perceive()
            order = self._priority() if self._priority is not None else range(self._n_boxes)
            cap = forward_cap(safety.position) if forward_cap is not None else math.inf
            hard = self._hard() if self._hard is not None else ()
            reference = navigator.reference(t)
            if self.detour is not None:
                # The primary level is what the filter never relaxes: the boxes not to push.
                last = self._safety_step
                primary = last.levels[0] if last is not None else tuple(hard)
                detour = self.detour.reference(t, safety.position, safety.velocity,
                                               boxes.positions, primary)
                if detour is not None:
                    reference = detour
            self._safety_step = safety.step(reference, pelvis, boxes.positions,
                                            boxes.velocities, order, cap, hard)
            require_finite("safety", "planner command [m/s]", self._safety_step.command)
        self._safety_ticks += 1
        assert self._safety_step is not None  # the planner's first tick came first
        return navigator.limit(t, self._safety_step.command, self.frame)
