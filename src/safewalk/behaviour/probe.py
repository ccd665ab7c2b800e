"""Probing unknown boxes: walk up to each box, kick its near face with the swing foot, move on.

A small state machine, pure Python/numpy: it sees the boxes' perceived poses and sizes (never
their masses) and the robot's pelvis position and heading, and tells the walking controller
where to stand and, once there, where the kicking swing foot should go. It asks the estimator
whether a box's mass is known once the box has settled (its ``classify`` callback). Frames:
world, z up; "near face" is the face of the box footprint that faces the robot's heading.

Per box: ``approach`` (walk to a standoff point in front of the near face, with the kicking
foot lined up on the face centre) → ``kick`` (the next swing of the kicking leg is retargeted
through the face, ``kick_depth`` past it, at the swing's low height) → ``settle`` (step back by
``retreat`` for ``settle_steps`` steps while the box slides to rest) → ``done``, or, when the
box did not slide (its mass is still unknown), back to ``approach`` for a stronger poke, up to
``max_pokes``. A box whose standoff is not reached within ``approach_max_steps`` is
abandoned unprobed (its mass stays unknown, and the safety planner holds it hard). After the
last box, ``return`` walks back to where probing started (with
``return_to_start``), so that what follows, the safety planner, starts outside every box's
margin rather than beside the box just kicked. The controller reports the end of the kicking
swing with :meth:`ProbePlanner.kick_finished`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from safewalk.biped import LEFT, RIGHT
from safewalk.config import ProbeConfig
from safewalk.geometry import HeadingFrame, vector_norm


@dataclass
class ProbeTarget:
    """What the controller should do this tick.

    Attributes:
        standoff: Pelvis position for the probe, world x, y [m] (None when probing is over).
        goal: Where to walk now: the standoff, or a transit point behind it while the
            lateral offset is large (None when probing is over).
        kick_leg: Leg whose next swing is the kick (0 left, 1 right), or None.
        kick_target: Foot-centre target of that kick, world x, y [m], or None.
        box: Index of the box being probed, or None.
        phase: ``approach``, ``kick``, ``settle``, ``return`` or ``done``.
    """

    standoff: np.ndarray | None
    goal: np.ndarray | None
    kick_leg: int | None
    kick_target: np.ndarray | None
    box: int | None
    phase: str

    @property
    def measured_box(self) -> int | None:
        """The box whose contact is a measurement now (kicked or settling), or None."""
        return self.box if self.phase in ("kick", "settle") else None


class ProbePlanner:
    """Visit the boxes one by one, nearest first, and kick each once.

    Args:
        config: Probing parameters.
        frame: The robot's heading frame; the near face is the one facing the heading.
        classify: Called when a box's settle phase ends; returns whether its mass is now known
            (None: always known). An unknown box (the poke did not slide it) is poked again,
            up to ``max_pokes``.
    """

    def __init__(self, config: ProbeConfig, frame: HeadingFrame,
                 classify: Callable[[int], bool] | None = None) -> None:
        self.config = config
        self.classify = classify
        self.pokes: dict[int, int] = {}
        self.abandoned: list[int] = []  # boxes whose standoff was never reached
        self._frame = frame
        self._order: list[int] | None = None
        self._current = 0
        self.phase = "approach"
        self._steps_in_phase = 0  # steps at the standoff (approach) or in the phase
        self._phase_steps = 0  # steps since the phase began
        self._plan: tuple[np.ndarray, int, np.ndarray] | None = None
        self._start: np.ndarray | None = None
        self._returned = False

    def poke_count(self, box: int) -> int:
        """Pokes of ``box`` finished so far."""
        return self.pokes.get(box, 0)

    @property
    def boxes_done(self) -> bool:
        """Whether every box has been probed (the robot may still be walking back)."""
        return self._order is not None and self._current >= len(self._order)

    @property
    def done(self) -> bool:
        """Whether probing is over: every box probed and, if configured, the robot back."""
        return self.boxes_done and (not self.config.return_to_start or self._returned)

    def _plan_box(self, pelvis: np.ndarray, centre: np.ndarray,
                  half_depth: float) -> tuple[np.ndarray, int, np.ndarray]:
        """Standoff pelvis point, kicking leg and kick target for one box."""
        cfg = self.config
        rel = self._frame.to_local(centre[:2] - pelvis)
        leg = LEFT if rel[1] >= 0.0 else RIGHT
        side = 1.0 if leg == LEFT else -1.0
        box_local = self._frame.to_local(centre[:2])
        face = box_local[0] - half_depth
        standoff_local = np.array([face - cfg.standoff, box_local[1] - side * cfg.foot_offset])
        target_local = np.array([face + cfg.kick_depth, box_local[1]])
        return self._frame.to_world(standoff_local), leg, self._frame.to_world(target_local)

    def update(self, pelvis: np.ndarray, box_positions: np.ndarray, box_half_depths: np.ndarray,
               step_completed: bool) -> ProbeTarget:
        """Advance the state machine.

        Args:
            pelvis: Pelvis x, y [m].
            box_positions: Perceived box centres (n, 2 or 3) [m].
            box_half_depths: Half extent of each box along the heading [m].
            step_completed: Whether a step (stance switch) happened since the last call.

        Returns:
            The current target.
        """
        if self._order is None:
            distance = np.linalg.norm(box_positions[:, :2] - pelvis, axis=1)
            self._order = [int(i) for i in np.argsort(distance)]
            self._start = np.array(pelvis[:2], float)
        if self.boxes_done and not self.done:
            if vector_norm(self._start - pelvis) < self.config.position_tolerance:
                self._returned = True
            else:
                return ProbeTarget(self._start, self._start, None, None, None, "return")
        if self.done:
            return ProbeTarget(None, None, None, None, None, "done")
        box = self._order[self._current]
        if self.phase == "approach":
            # Re-plan while approaching (the box may have been nudged); freeze at the kick.
            self._plan = self._plan_box(pelvis, box_positions[box], box_half_depths[box])
        assert self._plan is not None  # planned on the approach, which every box begins with
        standoff, leg, target = self._plan
        if step_completed:
            self._steps_in_phase += 1
            self._phase_steps += 1
        if self.phase == "approach":
            near = vector_norm(standoff - pelvis) < self.config.position_tolerance
            if not near:
                self._steps_in_phase = 0
            elif self._steps_in_phase >= self.config.dwell_steps:
                self._enter("kick")
            if self.phase == "approach" and self._phase_steps >= self.config.approach_max_steps:
                # Never settled at the standoff: leave the box unprobed (its mass unknown, so
                # the safety planner holds it hard) rather than kick from the wrong place.
                self.abandoned.append(box)
                self._current += 1
                self._enter("approach")
                return self.update(pelvis, box_positions, box_half_depths, False)
        elif self.phase == "settle" and self._steps_in_phase >= self.config.settle_steps:
            self.pokes[box] = self.pokes.get(box, 0) + 1
            known = self.classify(box) if self.classify is not None else True
            if known or self.pokes[box] >= self.config.max_pokes:
                self._current += 1
            self._enter("approach")
            return self.update(pelvis, box_positions, box_half_depths, False)
        kick = self.phase == "kick"
        goal = standoff
        if self.phase == "settle":
            goal = standoff - self._frame.to_world(np.array([self.config.retreat, 0.0]))
        elif self.phase == "approach":
            # Cross over laterally well behind the boxes: sideways stepping drifts forward, and
            # a drift at the standoff's depth walks into them.
            lateral = self._frame.to_local(standoff - pelvis)[1]
            if abs(lateral) > self.config.transit_lateral_tolerance:
                backoff = np.array([self.config.transit_backoff, 0.0])
                goal = standoff - self._frame.to_world(backoff)
        return ProbeTarget(standoff, goal, leg if kick else None, target if kick else None, box,
                           self.phase)

    def kick_finished(self) -> None:
        """The controller reports that the kicking swing has landed."""
        if self.phase == "kick":
            self._enter("settle")

    def _enter(self, phase: str) -> None:
        self.phase = phase
        self._steps_in_phase = 0
        self._phase_steps = 0
