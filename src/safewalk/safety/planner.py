"""The safety planner: a double integrator filtered by prioritised CBFs, tracked by the robot.

Planning model (paper section 3.2): x = [φ, φ̇] ∈ ℝ⁴, φ̈ = u, the horizontal pelvis position of
a point robot. Each planner tick (``SafetyConfig.rate_hz``):

1. Desired input from the goal reference: v^d = s · K_p (p^{R,d}(t) − φ), limited in norm to
   the navigation speed, with s = max(0, 1 − ‖φ − p‖ / max_lead) (p the robot's pelvis): the
   planner waits for a robot that lags it; then u^d = k_v (v^d − φ̇).
2. One exponential-CBF condition per obstacle (``safety.cbf.barrier_constraint``, relative
   degree 2 handled by ψ = ḣ + k₁h, ψ̇ + k₂ψ ≥ 0, affine in u), grouped into priority levels by
   the estimator's order (heavier first, unknown first of all) as the configured filter of
   ``safewalk.safety.filters.FILTERS`` groups them (`SafetyFilter.levels`): the paper's filter
   takes the first obstacle as primary and the rest as its secondary level; the lexicographic
   filter one level per obstacle, adding a tracking level (u = u^d) right below the primary
   (`SafetyFilter.with_progress`), so that reaching the goal outranks every obstacle but the
   first; the hard filter one level with all.
3. The filtered u is held over the tick and integrated exactly (zero-order hold):
   φ ← φ + φ̇ dt + ½u dt², φ̇ ← φ̇ + u dt.
4. The robot is handed the safe velocity with a position correction, v_cmd = φ̇ + k_t (φ − p),
   which the H-LIP stepping layer tracks.

The margin ζ_i = (r_i + d + e)² − r_i² of each obstacle makes h_i ≥ 0 at the planner state keep
the robot's whole body clear, with d the robot's reach from its pelvis at box height and e its
tracking deviation from the planner (both found from data by ``safewalk margin``). Pure numpy:
no MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from safewalk.config import SafetyConfig
from safewalk.geometry import HeadingFrame
from safewalk.safety.cbf import (
    DiskBarrier,
    SegmentBarrier,
    barrier_constraint,
    margin_for_extent,
    segment_constraint,
)
from safewalk.safety.filters import FILTERS, FilterResult
from safewalk.safety.filters.base import Constraint, Level


@dataclass(frozen=True)
class PlannerStep:
    """What one planner tick produced (logged by the runner).

    Attributes:
        command: Velocity command for the robot, world x, y [m/s].
        position: Planner position φ after the tick [m].
        velocity: Planner velocity φ̇ after the tick [m/s].
        desired_input: u^d [m/s²].
        result: The filter's output (input, status, per-level slack, exit flags).
        h: Barrier value of each obstacle at the planner state, with its margin [m²].
        levels: The priority levels used, highest first (obstacle indices).
        wall_h: Barrier value of each wall at the planner state [m²].
    """

    command: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    desired_input: NDArray[np.float64]
    result: FilterResult
    h: NDArray[np.float64]
    levels: tuple[tuple[int, ...], ...]
    wall_h: NDArray[np.float64]


class SafetyPlanner:
    """Double-integrator planner with a prioritised CBF safety filter.

    Args:
        config: Filter choice, gains and limits.
        radii: Circumscribed footprint radius r_i of each obstacle [m].
        speed_max: Norm limit on v^d [m/s].
        position_gain: K_p of v^d = K_p (p^{R,d} − φ) [1/s].
        velocity_box: Bounds (backward, forward, lateral) [m/s] on the planner velocity in
            the heading frame, the paper's bounded velocity range: after each tick φ̇ is
            clipped to them (what the robot can track; inside a margin the CBF alone would
            ask for an arbitrarily fast escape). None: no bound.
        heading: Heading defining the frame of ``velocity_box`` [rad].
        fixed_order: Obstacle indices, highest priority first, that replace the order passed
            to :meth:`step` (``controller.safety.priority``); empty: use the passed order.
        walls: The known walls, each a barrier h = d² − ρ² with ρ its half thickness plus the
            robot's reach and tracking margin (`wall_radius`). Their conditions join the
            primary level whatever the filter: hard, never relaxed for a box.

    Raises:
        ValueError: On non-positive limits or gains, or negative radii.
    """

    def __init__(self, config: SafetyConfig, radii: Sequence[float], speed_max: float,
                 position_gain: float, velocity_box: tuple[float, float, float] | None = None,
                 heading: float = 0.0, fixed_order: Sequence[int] = (),
                 walls: Sequence[SegmentBarrier] = ()) -> None:
        if not (speed_max > 0.0 and position_gain > 0.0):
            raise ValueError(f"speed_max and position_gain must be > 0, got {speed_max!r}, "
                             f"{position_gain!r}")
        self.config = config
        self.dt = 1.0 / config.rate_hz
        self.speed_max = float(speed_max)
        self.position_gain = float(position_gain)
        self.radii = [float(r) for r in radii]
        reach = config.extent + config.tracking_margin
        self.margins = [margin_for_extent(r, reach) for r in self.radii]
        # Radius of each barrier's zero level round its centre, √(r_i² + ζ_i) [m].
        self.keepout_radii = [math.sqrt(r * r + z)
                              for r, z in zip(self.radii, self.margins, strict=True)]
        self.filter = FILTERS[config.filter].from_config(config)
        self.velocity_box = velocity_box
        self.fixed_order = tuple(fixed_order)
        self.walls = tuple(walls)
        self._frame = HeadingFrame.from_yaw(heading)
        self.position = np.zeros(2)
        self.velocity = np.zeros(2)

    def reset(self, position: NDArray[np.float64], velocity: NDArray[np.float64]) -> None:
        """Start the planner at the robot's pelvis position and velocity [m, m/s]."""
        self.position = np.array(position, float)[:2]
        self.velocity = np.array(velocity, float)[:2]

    def _clip_velocity(self, velocity: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.velocity_box is None:
            return velocity
        back, forward, lateral = self.velocity_box
        sagittal, side = self._frame.clip_local(float(velocity[0]), float(velocity[1]), back,
                                                forward, lateral)
        return np.array(self._frame.world(sagittal, side))

    def barriers(self, centres: NDArray[np.float64]) -> list[DiskBarrier]:
        """Disk barriers at the perceived obstacle centres (n, ≥2) [m]."""
        return [DiskBarrier((float(c[0]), float(c[1])), r, z)
                for c, r, z in zip(centres, self.radii, self.margins, strict=True)]

    def step(self, reference: NDArray[np.float64], pelvis: NDArray[np.float64],
             centres: NDArray[np.float64], obstacle_velocities: NDArray[np.float64],
             order: Sequence[int], forward_cap: float = math.inf,
             hard: Sequence[int] = ()) -> PlannerStep:
        """Advance one planner tick.

        ``forward_cap`` bounds the planned velocity's part along the heading by scaling the
        whole velocity (never by turning it): with h ≥ 0, scaling v by s ∈ [0, 1] scales
        ḣ = ∇h·v by s, so every barrier condition ḣ ≥ −α(h) the filter met still holds.

        Args:
            reference: Goal reference position p^{R,d}(t) [m].
            pelvis: Robot pelvis x, y [m].
            centres: Perceived obstacle centres (n, ≥2) [m].
            obstacle_velocities: Perceived obstacle velocities (n, ≥2) [m/s].
            order: Obstacle indices, highest priority first (every obstacle once).
            forward_cap: Largest planned speed along the heading [m/s], ≥ 0 (the feet's clear
                path ahead, ``safewalk.control.contact``); inf: none.
            hard: Obstacles that join the primary level whatever their rank (boxes beyond the
                robot's push capability: never to be pushed).

        Returns:
            The command for the robot and the tick's record.
        """
        cfg = self.config
        phi, phi_dot = self.position, self.velocity
        lag = math.hypot(phi[0] - pelvis[0], phi[1] - pelvis[1])
        scale = max(0.0, 1.0 - lag / cfg.max_lead)
        v_des = self.position_gain * (np.asarray(reference[:2], float) - phi)
        speed = math.hypot(v_des[0], v_des[1])
        if speed > self.speed_max:
            v_des *= self.speed_max / speed
        u_des = cfg.velocity_gain * (scale * v_des - phi_dot)
        state = np.concatenate((phi, phi_dot))
        barriers = self.barriers(centres)
        rows = []
        h = np.empty(len(barriers))
        for i, barrier in enumerate(barriers):
            a, b, h[i] = barrier_constraint(state, barrier, cfg.k1, cfg.k2,
                                            obstacle_velocities[i][:2])
            rows.append((a, b))
        levels = _harden(self.filter.levels(self.fixed_order or order), hard)
        level_rows: list[Level] = [[rows[i] for i in level] for level in levels]
        wall_h = np.empty(len(self.walls))
        if self.walls:
            wall_rows: list[Constraint] = []
            for j, wall in enumerate(self.walls):
                a, b, wall_h[j] = segment_constraint(state, wall, cfg.k1, cfg.k2)
                wall_rows.append((a, b))
            level_rows = ([[*wall_rows, *level_rows[0]], *level_rows[1:]] if level_rows
                          else [wall_rows])
        condition_levels = self.filter.with_progress(level_rows, u_des)
        result = self.filter(state, u_des, condition_levels)
        u = result.u
        dt = self.dt
        self.position = phi + phi_dot * dt + 0.5 * u * dt * dt
        self.velocity = self._clip_velocity(phi_dot + u * dt)
        forward = self._frame.cos * self.velocity[0] + self._frame.sin * self.velocity[1]
        if forward > forward_cap:
            self.velocity *= max(forward_cap, 0.0) / forward
        for i, barrier in enumerate(barriers):
            h[i] = barrier.value(self.position)
        for j, wall in enumerate(self.walls):
            wall_h[j] = wall.value(self.position)
        command = self.velocity + cfg.tracking_gain * (self.position - np.asarray(pelvis[:2]))
        return PlannerStep(command, self.position.copy(), self.velocity.copy(), u_des, result,
                           h, tuple(tuple(level) for level in levels), wall_h)


def wall_radius(thickness: float, config: SafetyConfig) -> float:
    """ρ of a wall's barrier [m].

    Half its ``thickness`` [m] plus the robot's reach and tracking margin, the d + e of the
    boxes' ζ (``config.extent + config.tracking_margin``).
    """
    return 0.5 * thickness + config.extent + config.tracking_margin


def _harden(levels: list[list[int]], hard: Sequence[int]) -> list[list[int]]:
    """``levels`` with the ``hard`` obstacles moved into the first (primary) level."""
    if not hard or not levels:
        return levels
    moved = [i for level in levels[1:] for i in level if i in hard]
    if not moved:
        return levels
    rest = [[i for i in level if i not in moved] for level in levels[1:]]
    return [levels[0] + moved] + [level for level in rest if level]
