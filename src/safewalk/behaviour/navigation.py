"""Goal navigation: a cubic pelvis reference from start to goal and the velocity P law.

The paper (section IV-A): a pelvis reference p^{R,d}(t) by cubic-spline interpolation from the
start to the destination and v^{R,d} = K_p (p^{R,d} − p^R), with speed limits here. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np

from safewalk.config import NavigationConfig
from safewalk.geometry import HeadingFrame, vector_norm


class Navigator:
    """Pelvis reference and desired velocity toward a goal.

    The reference is the cubic Hermite segment with zero end velocities,
    p_ref(t) = p0 + (p1 − p0)(3s² − 2s³), s = clip((t − t0)/T, 0, 1), whose duration T makes its
    peak speed 1.5 |p1 − p0| / T equal to ``config.ref_speed``.

    Args:
        start: Pelvis start position x, y [m].
        goal: Goal x, y [m].
        config: Gains and limits.
        start_time: Time at which the reference leaves the start [s].
    """

    def __init__(self, start: np.ndarray, goal: np.ndarray, config: NavigationConfig,
                 start_time: float = 0.0) -> None:
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.config = config
        self.start_time = start_time
        distance = float(np.linalg.norm(self.goal - self.start))
        self.duration = max(1.5 * distance / config.ref_speed, 1e-6)
        self._command = (0.0, 0.0)
        self._command_time: float | None = None

    def reference(self, t: float) -> np.ndarray:
        """Pelvis reference position p^{R,d}(t) [m]."""
        s = min(max((t - self.start_time) / self.duration, 0.0), 1.0)
        return self.start + (self.goal - self.start) * (3 * s * s - 2 * s * s * s)

    def restart(self, t: float, position: np.ndarray) -> None:
        """Start a new reference from ``position`` at time ``t`` (after a detour, e.g. probing).

        The rate-limited command is kept, so the velocity stays continuous.
        """
        self.start = np.asarray(position, float).copy()
        self.start_time = t
        distance = float(np.linalg.norm(self.goal - self.start))
        self.duration = max(1.5 * distance / self.config.ref_speed, 1e-6)

    def velocity_toward(self, t: float, position: np.ndarray, frame: HeadingFrame,
                        target: np.ndarray) -> np.ndarray:
        """Velocity to stop at a point target, with the limits of :meth:`desired_velocity`.

        v = e/|e| · min(K_p |e|, √(a |e|)), e = target − p: the braking curve √(a|e|) (half the
        ideal √(2a|e|), since the walking robot lags its command by about a step) lets the
        rate-limited command come to rest at the target instead of overshooting it.
        """
        error = np.asarray(target) - position
        distance = vector_norm(error)
        if distance < 1e-9:
            return self.limit(t, np.zeros(2), frame)
        speed = min(self.config.kp * distance, math.sqrt(self.config.accel_max * distance))
        return self.limit(t, error * (speed / distance), frame)

    def desired_velocity(self, t: float, position: np.ndarray, frame: HeadingFrame) -> np.ndarray:
        """v^{R,d} = K_p (p^{R,d}(t) − p), limited per axis and in rate, heading frame [m/s].

        The rate limit (``accel_max``) makes the call stateful: call it once per planner tick
        with increasing ``t``.

        Args:
            t: Time [s].
            position: Measured pelvis x, y [m].
            frame: The robot's heading frame, defining the sagittal (x) and lateral (y) axes.

        Returns:
            Desired velocity in the heading frame (sagittal, lateral) [m/s].
        """
        return self.limit(t, self.config.kp * (self.reference(t) - position), frame)

    def limit(self, t: float, v_world: np.ndarray, frame: HeadingFrame) -> np.ndarray:
        """Heading-frame velocity with per-axis speed limits and the acceleration limit.

        Scalar arithmetic: this runs at the planner rate, where numpy's per-call overhead on
        2-vectors costs more than the math.
        """
        cfg = self.config
        sagittal, lateral = frame.clip_local(float(v_world[0]), float(v_world[1]),
                                             cfg.backward_speed_max, cfg.speed_max,
                                             cfg.lateral_speed_max)
        # The robot starts at rest: the first command is ramped from zero too.
        elapsed = 0.0 if self._command_time is None else max(t - self._command_time, 0.0)
        max_change = cfg.accel_max * elapsed
        last_x, last_y = self._command
        sagittal = last_x + min(max(sagittal - last_x, -max_change), max_change)
        lateral = last_y + min(max(lateral - last_y, -max_change), max_change)
        self._command = (sagittal, lateral)
        self._command_time = t
        return np.array([sagittal, lateral])
