"""The controller's view of the boxes: noisy pose and twist, and a causal acceleration estimate.

This is the only path from the simulated boxes to the controller (DESIGN.md 1): it reads each
box's free joint (pose and twist) and nothing else, so the controller never sees a box's mass
or any MuJoCo contact force.

MuJoCo conventions used here (checked against ``mj_objectVelocity`` in
``tests/test_perception.py``): a free joint's ``qpos`` is ``[p, q]``, the body origin in the
world frame and the body→world unit quaternion ``(w, x, y, z)``; its ``qvel`` is ``[v, ω_b]``,
the linear velocity of the body origin in the WORLD frame and the angular velocity in the
BODY frame. The world-frame angular velocity is ``ω = R(q) ω_b``.

Frames: world, ``z`` up. A box body's origin is its centre (the scene gives each box one
centred geom), so "position" is the box centre.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.scenario import Perception

__all__ = ["BoxAccelerationFilter", "BoxObservation", "BoxObserver"]


@dataclass(frozen=True)
class BoxObservation:
    """What the controller knows about all boxes at one instant (arrays are read-only).

    Attributes:
        position: ``(n, 3)`` box centres [m], world frame.
        yaw: ``(n,)`` rotation of each box about world ``z`` [rad], in ``[-π, π)``: the
            heading of the box's x axis, ``atan2(2(wz + xy), 1 − 2(y² + z²))`` (the ZYX yaw,
            exact for an upright box).
        linear_velocity: ``(n, 3)`` velocity of each box centre [m/s], world frame.
        angular_velocity: ``(n, 3)`` angular velocity [rad/s], world frame.
        time: Simulation time of the observation [s].
    """

    position: NDArray[np.float64]
    yaw: NDArray[np.float64]
    linear_velocity: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    time: float


class BoxObserver:
    """Reads the boxes' pose and twist from the simulation and adds Gaussian sensor noise.

    Noise (independent, zero-mean, standard deviations from ``noise``; the meaning of
    :class:`safewalk.scenario.Perception`): ``position_noise_m`` on the centre's x and y,
    ``velocity_noise_mps`` on vx and vy, ``yaw_noise_rad`` on the yaw. The vertical components
    and the angular velocity are exact: boxes rest on a known floor, and nothing in the
    controller uses a box's spin beyond its yaw. Every call draws the same number of normal
    variates whatever the σ, so with one seed, turning one noise on does not change the samples
    another noise gets.

    The pose comes from the free joint's ``qpos`` rather than ``data.xpos``/``xquat``: those are
    only refreshed by a forward pass, so after ``mj_step`` they lag ``qpos``/``qvel`` by one
    step, while ``qpos`` and ``qvel`` always describe the same instant (whatever the tick order).

    Args:
        model: Compiled model.
        box_bodies: Body ids of the boxes; each must be a free body (its first joint free).
        noise: Standard deviations of the sensor noise.
        rng: Source of the noise; the observer owns its stream from here on.

    Raises:
        ValueError: A body has no free joint.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        box_bodies: Sequence[int],
        noise: Perception,
        rng: np.random.Generator,
    ) -> None:
        qpos_adr, dof_adr = [], []
        for body in box_bodies:
            joint = int(model.body_jntadr[body])
            if joint < 0 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
                raise ValueError(f"body {body} ({model.body(body).name!r}) is not a free body")
            qpos_adr.append(int(model.jnt_qposadr[joint]))
            dof_adr.append(int(model.jnt_dofadr[joint]))
        qpos_adr_arr = np.array(qpos_adr, dtype=np.intp).reshape(-1, 1)
        dof_adr_arr = np.array(dof_adr, dtype=np.intp).reshape(-1, 1)
        self._pos_idx = qpos_adr_arr + np.arange(3)
        self._quat_idx = qpos_adr_arr + np.arange(3, 7)
        self._lin_idx = dof_adr_arr + np.arange(3)
        self._ang_idx = dof_adr_arr + np.arange(3, 6)
        self._n = len(box_bodies)
        # σ for the 5 noisy channels per box: x, y, vx, vy, yaw.
        self._sigma = np.array([noise.position_noise_m, noise.position_noise_m,
                                noise.velocity_noise_mps, noise.velocity_noise_mps,
                                noise.yaw_noise_rad])
        self._rng = rng

    def observe(self, data: mujoco.MjData) -> BoxObservation:
        """One noisy observation of every box at ``data.time``.

        Args:
            data: Simulation state; only ``qpos``, ``qvel`` and ``time`` are read.

        Returns:
            The observation; its arrays are fresh copies, read-only.
        """
        position = data.qpos[self._pos_idx]
        quat = data.qpos[self._quat_idx]
        body_rate = data.qvel[self._ang_idx]
        angular = np.empty((self._n, 3))
        # ω = R(q) ω_b per box: MuJoCo's own C routines beat numpy's per-call overhead for the
        # handful of boxes in a scene.
        for i in range(self._n):
            mujoco.mju_normalize4(quat[i])
            mujoco.mju_rotVecQuat(angular[i], body_rate[i], quat[i])
        w, x, y, z = quat.T
        yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        linear = data.qvel[self._lin_idx]

        eps = self._rng.standard_normal((self._n, 5)) * self._sigma
        position[:, :2] += eps[:, 0:2]
        linear[:, :2] += eps[:, 2:4]
        # Wrap after the noise so the yaw stays in [-π, π) whatever its σ.
        yaw = np.mod(yaw + eps[:, 4] + math.pi, 2.0 * math.pi) - math.pi

        for arr in (position, yaw, linear, angular):
            arr.flags.writeable = False
        return BoxObservation(position, yaw, linear, angular, float(data.time))


class BoxAccelerationFilter:
    """Causal acceleration of each box from its observed velocity: a differentiating low-pass.

    Per box and per world axis, the observed velocity ``v`` drives a second-order low-pass
    whose state is the filtered velocity ``v_f`` and its derivative ``a_f``::

        dv_f/dt = a_f
        da_f/dt = ω² (v − v_f) − 2ζω a_f          ω = 2π f_c

    so ``a_f`` is the exact time derivative of ``v_f`` and, from ``v`` to ``a_f``,
    ``A(s) = s · ω² / (s² + 2ζω s + ω²)``: the derivative seen through a low-pass ``H(s)``
    (Butterworth for the default ``ζ = 1/√2``: ``|H| = 1/√(1 + (f/f_c)⁴)``, −3 dB and 90° of
    phase lag at ``f_c``). Steady responses: a constant acceleration (velocity ramp) is
    recovered exactly, with ``v_f`` lagging ``v`` by ``2ζ/ω`` seconds (22.5 ms at 10 Hz).
    The velocity estimate ``v_f`` is exposed too, so a caller fitting ``f = m (a + μ g v̂)``
    uses velocity and acceleration filtered alike (DESIGN.md 2: least squares needs signals
    smoothed alike; a force fed through a filter with the same ``H(s)`` lines up with both).

    Discretisation: trapezoidal (Tustin) between successive samples, which keeps the DC gain
    and the ramp response exact and is unconditionally stable for any step; its frequency
    warping at 2 kHz (0.008% at 10 Hz, 0.2% at 50 Hz) is ignored. The step may vary between
    calls; the discrete matrices are recomputed only when it changes.

    The first sample initialises ``v_f = v``, ``a_f = 0`` (a box is at rest before it is
    touched), so the estimate needs about ``3/(ζω)`` (≈ 70 ms at 10 Hz) to settle after a
    start with the box already moving.

    Args:
        n_boxes: Number of boxes.
        cutoff_hz: Cutoff frequency ``f_c`` [Hz].
        damping: Damping ratio ``ζ`` of the low-pass.

    Raises:
        ValueError: Non-positive cutoff or damping, or negative box count.
    """

    def __init__(self, n_boxes: int, cutoff_hz: float = 10.0,
                 damping: float = 1.0 / math.sqrt(2.0)) -> None:
        if n_boxes < 0:
            raise ValueError(f"n_boxes must be >= 0, got {n_boxes}")
        if not (cutoff_hz > 0.0 and math.isfinite(cutoff_hz)):
            raise ValueError(f"cutoff_hz must be positive and finite, got {cutoff_hz}")
        if not (damping > 0.0 and math.isfinite(damping)):
            raise ValueError(f"damping must be positive and finite, got {damping}")
        self._n = n_boxes
        omega = 2.0 * math.pi * cutoff_hz
        self._a = np.array([[0.0, 1.0], [-omega * omega, -2.0 * damping * omega]])
        self._b = np.array([0.0, omega * omega])
        self._lag = 2.0 * damping / omega
        self._t: float | None = None
        self._step = math.nan
        self._phi = np.eye(2)
        self._gamma = np.zeros(2)
        # State rows: filtered velocity, acceleration; columns: box-major (n * 3) channels.
        self._state = np.zeros((2, 3 * n_boxes))
        self._u_prev = np.zeros(3 * n_boxes)

    @property
    def ramp_lag_s(self) -> float:
        """Delay of the filtered velocity behind a velocity ramp, ``2ζ/ω`` [s]."""
        return self._lag

    @property
    def velocity(self) -> NDArray[np.float64]:
        """``(n, 3)`` filtered velocity ``v_f`` [m/s], world frame, at the last update."""
        return self._state[0].reshape(self._n, 3).copy()

    @property
    def acceleration(self) -> NDArray[np.float64]:
        """``(n, 3)`` acceleration estimate ``a_f`` [m/s²], world frame, at the last update."""
        return self._state[1].reshape(self._n, 3).copy()

    def update(self, t: float, velocity: ArrayLike) -> NDArray[np.float64]:
        """Feed one velocity sample and return the acceleration estimate.

        Args:
            t: Sample time [s]; must not decrease. A repeated time returns the last estimate
                without using the new sample.
            velocity: ``(n, 3)`` observed box velocities [m/s], world frame.

        Returns:
            ``(n, 3)`` acceleration estimates [m/s²], world frame (zeros on the first call).

        Raises:
            ValueError: Wrong shape, or ``t`` earlier than the previous sample.
        """
        u = np.asarray(velocity, dtype=float)
        if u.shape != (self._n, 3):
            raise ValueError(f"velocity must have shape ({self._n}, 3), got {u.shape}")
        u = u.reshape(-1)
        if self._t is None:
            self._state[0] = u
            self._state[1] = 0.0
        else:
            step = t - self._t
            if step < 0.0:
                raise ValueError(f"time went backwards: {t} after {self._t}")
            if step == 0.0:
                return self.acceleration
            # Steps from accumulated float times differ in the last bits: only a real change
            # of rate needs new matrices.
            if not abs(step - self._step) <= 1e-9 * self._step:
                self._discretise(step)
            self._state = self._phi @ self._state + np.outer(self._gamma,
                                                             0.5 * (u + self._u_prev))
        self._t = float(t)
        self._u_prev = u
        return self.acceleration

    def _discretise(self, step: float) -> None:
        """Tustin matrices: ``x_k = Φ x_{k−1} + Γ (u_k + u_{k−1})/2``.

        ``Φ = (I − A h/2)⁻¹ (I + A h/2)``, ``Γ = (I − A h/2)⁻¹ B h``.
        """
        half = 0.5 * step * self._a
        inv = np.linalg.inv(np.eye(2) - half)
        self._phi = inv @ (np.eye(2) + half)
        self._gamma = inv @ self._b * step
        self._step = step
