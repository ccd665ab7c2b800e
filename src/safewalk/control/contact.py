"""Contact-aware stepping near the boxes: a stage of the walking controller (on by default).

After probing, every control tick, on the boxes as perceived (``safewalk.gait.footholds`` has
the geometry; ``FootholdConfig`` the parameters and what was measured):

* **speed cap** — the safety planner's speed along the heading is capped by the clear path
  ahead of the planned foot lanes (:meth:`BoxContact.forward_cap`), so the plan stops where the
  feet would meet a box face-on instead of walking the swing foot into it, or, where the box
  may be pushed, walks on into it no faster than ``push_speed``;
* **pokes** (off by default) — a box the plan has stopped at, if it may be pushed (any but the
  first in the barrier order, the heaviest by the estimates), is pushed with the probe's kick
  by the foot in its lane (:meth:`BoxContact.poke`);
* **push model** — while the swing foot touches a pushable box, its slide force μ m̂ g enters
  the H-LIP's pre-impact prediction (:meth:`BoxContact.push_acceleration`);
* **landing clip** (an ablation, measured harmful) — landing points moved out of the boxes'
  grown footprints (:meth:`BoxContact.clear_landing`).

Pure Python on perceived poses and the controller's own estimates; MuJoCo-free.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from safewalk.behaviour.command import VelocityCommand
from safewalk.biped import LEFT, RIGHT
from safewalk.estimation.interaction import InteractionSensing
from safewalk.gait.footholds import FootholdGuard, Footprint, inside_depth
from safewalk.gait.scheduler import KickRequest
from safewalk.gait.stepping import StepPlan
from safewalk.geometry import HeadingFrame
from safewalk.percepts import BoxView

BACK_OFF_REACH = 0.3
"""How far into a box's grown footprint a lane's clear path is still measured (as a negative
distance) [m]."""


class BoxContact:
    """The contact-aware stepping stage (module docstring).

    Args:
        guard: The footprint geometry and its configuration.
        frame: The heading frame.
        step_width: The gait's step width W: the feet land W/2 either side of the pelvis [m].
        robot_mass: The robot's mass M [kg].
        poke: The kick's reach cap [m] and swing apex height [m] (the probe's).
        priority: The barrier order, highest first; None: index order.
        interaction: The estimator (for the boxes' slide forces), or None.
    """

    def __init__(self, guard: FootholdGuard, frame: HeadingFrame, step_width: float,
                 robot_mass: float, poke: tuple[float, float],
                 priority: Callable[[], Sequence[int]] | None,
                 interaction: InteractionSensing | None) -> None:
        self.guard = guard
        self.config = guard.config
        self.frame = frame
        self.half_width = 0.5 * step_width
        self.robot_mass = robot_mass
        self._poke = poke
        self._priority = priority
        self._interaction = interaction
        self.footprints: list[Footprint] = []
        # The same, grown laterally by the foot's extent less min_overlap (a box the feet may
        # not push) or push_overlap (one they may): what blocks a foot lane.
        self._lanes: list[Footprint] = []
        self._push_lanes: list[Footprint] = []
        self._pending: KickRequest | None = None  # a push poke not begun yet
        self._next_poke_step = 0  # the step count from which another push poke may start

    def perceive(self, boxes: BoxView) -> None:
        """Take in this tick's boxes."""
        guard = self.guard
        self.footprints = guard.footprints(boxes.positions, boxes.half_sizes, boxes.yaws)
        self._lanes = guard.footprints(boxes.positions, boxes.half_sizes, boxes.yaws,
                                       side_overlap=self.config.min_overlap)
        self._push_lanes = guard.footprints(boxes.positions, boxes.half_sizes, boxes.yaws,
                                            side_overlap=self.config.push_overlap)

    def pushable(self) -> list[bool]:
        """Per box, whether the feet may push it: all but the first of the barrier order."""
        order = list(self._priority()) if self._priority is not None else [0]
        return [not order or i != order[0] for i in range(len(self.footprints))]

    def distance(self, point: NDArray[np.float64]) -> float:
        """How far ``point`` (world, ≥ 2) is from the nearest box's grown footprint [m].

        The larger of the distances along the footprint's two axes (the L∞ distance to the
        rectangle), negative inside; inf without boxes.
        """
        x, y = float(point[0]), float(point[1])
        return min((-inside_depth(x, y, f) for f in self.footprints), default=math.inf)

    def _lane_free(self, x: float, y: float, pushable: Sequence[bool],
                   ) -> tuple[tuple[float, int], tuple[float, int]]:
        """Clear path and blocking box of the left and right foot lanes of a pelvis at x, y."""
        lanes = [push if may else hard for hard, push, may
                 in zip(self._lanes, self._push_lanes, pushable, strict=True)]
        out = []
        for side in (self.half_width, -self.half_width):
            dx, dy = self.frame.world(0.0, side)
            out.append(self.guard.free_distance(x + dx, y + dy, lanes,
                                                self.config.slow_horizon,
                                                behind=BACK_OFF_REACH))
        return out[0], out[1]

    def forward_cap(self, position: NDArray[np.float64]) -> float:
        """The planned speed along the heading the feet's clear path allows at ``position``.

        v_x ≤ k (d + d_stop), d the shorter clear path along the heading of the two foot lanes
        (W/2 either side of the planned pelvis ``position``, where the feet land) to a box's
        footprint (negative once inside), a lane counting when its foot would overlap the box's
        face by at least ``min_overlap``, or ``push_overlap`` for a box the feet may push
        (negative: pass that near its side): a one-sided position law on the plan. The plan
        stops where the feet would land ``stop_depth`` into a box's footprint and goes on as a
        pushed box gives way; a lane ended by a box that may be pushed is capped at no less
        than ``push_speed`` (the feet push it at that speed). The pelvis follows the plan's
        position (the planner's tracking term), which also draws it back if the gait creeps
        on. inf with no box within ``slow_horizon``.
        """
        if not self._lanes:
            return math.inf
        cfg = self.config
        pushable = self.pushable()
        near = [(free, box) for free, box in self._lane_free(float(position[0]),
                                                             float(position[1]), pushable)
                if free < cfg.slow_horizon]
        if not near:
            return math.inf
        cap = math.inf
        for free, box in near:
            lane = max(cfg.slow_gain * (free + cfg.stop_depth), 0.0)
            if box >= 0 and pushable[box]:
                lane = max(lane, cfg.push_speed)
            cap = min(cap, lane)
        return cap

    def poke(self, command: VelocityCommand, com: NDArray[np.float64],
             step_count: int) -> VelocityCommand:
        """The command with a push poke for the next swing of a blocked lane's leg, if due.

        When a foot lane's clear path is shorter than ``poke_trigger`` and the box that ends it
        may be pushed, the next swing of that lane's leg pokes through the box's near face,
        aiming the foot centre ``push_depth`` past it (the probe's reach cap and swing height),
        and lands where the stepping law says; ``poke_interval_steps`` steps pass before the
        next. The speed cap keeps the COM behind the face meanwhile, so the poke moves the box
        and not the robot into it.
        """
        cfg = self.config
        if self._pending is None and step_count >= self._next_poke_step and self._lanes:
            pushable = self.pushable()
            best: tuple[float, int] | None = None
            for leg, (free, box) in zip((LEFT, RIGHT), self._lane_free(float(com[0]),
                                                                       float(com[1]), pushable),
                                        strict=True):
                if box >= 0 and pushable[box] and free < cfg.poke_trigger and (
                        best is None or free < best[0]):
                    best = (free, leg)
            if best is not None:
                free, leg = best
                side = self.half_width if leg == LEFT else -self.half_width
                reach = max(free + cfg.clearance + self.guard.foot_half_length
                            + cfg.push_depth, cfg.push_depth)
                x, y = self.frame.world(reach, side)
                self._pending = KickRequest(leg, np.array([float(com[0]) + x,
                                                           float(com[1]) + y]), *self._poke)
        if self._pending is None:
            return command
        return command._replace(kick=self._pending)

    def swing_started(self, kicking: bool, step_count: int) -> None:
        """A swing began; ``kicking`` whether the gait took the pending poke for it."""
        if self._pending is not None and kicking:
            self._pending = None
            self._next_poke_step = step_count + 1 + self.config.poke_interval_steps

    def push_acceleration(self, foot: NDArray[np.float64]) -> tuple[float, float]:
        """The robot's expected acceleration from the push its swing foot makes now.

        While the swing foot's tracked point ``foot`` touches a pushable box (``clearance``
        inside its grown footprint, less ``contact_tolerance``), the box resists with the
        force that slides it, F = μ m̂ g (declared μ, estimated mass), against the walk: the
        H-LIP sees a = −κ F / M along the heading for the rest of the step, κ =
        ``push_force_gain``. A box whose mass is not known adds nothing.

        Returns:
            (sagittal, lateral) acceleration, heading frame [m/s²].
        """
        interaction, cfg = self._interaction, self.config
        if interaction is None or not cfg.model_push:
            return (0.0, 0.0)
        force = 0.0
        for i, (footprint, pushable) in enumerate(zip(self.footprints, self.pushable(),
                                                      strict=True)):
            if pushable and inside_depth(float(foot[0]), float(foot[1]), footprint) >= (
                    cfg.clearance - cfg.contact_tolerance):
                slide = interaction.slide_force(i)
                if slide is not None:
                    force += slide
        return (-cfg.push_force_gain * force / self.robot_mass, 0.0)

    def clear_landing(self, step: StepPlan, pivot: NDArray[np.float64],
                      pivot_to_point: NDArray[np.float64],
                      swing_start: NDArray[np.float64]) -> StepPlan:
        """The step with its landing point moved out of the boxes' footprints (``clip_landing``).

        Args:
            step: The stepping law's step from the stance pivot, heading frame [m].
            pivot: The stance pivot, world (≥ 2,) [m].
            pivot_to_point: The swing foot's pivot-to-tracked-point offset, heading frame [m].
            swing_start: The swing's lift-off point, world (≥ 2,) [m].
        """
        frame = self.frame
        local = np.array([step.x + pivot_to_point[0], step.y + pivot_to_point[1]])
        target = pivot[:2] + frame.to_world(local)
        landing = self.guard.land(swing_start, target, self.footprints, self.pushable())
        if landing.box < 0:
            return step
        cleared = frame.to_local(np.array([landing.x, landing.y]) - pivot[:2]) - pivot_to_point
        return StepPlan(float(cleared[0]), float(cleared[1]), step.correction, landing.box)
