"""The controller's view of the boxes: noisy pose and twist, and their footprint geometry.

This is the only path from the simulated boxes to the controller (``docs/design.md`` §1): it
reads each box's free joint (pose and twist) and nothing else, so the controller never sees a
box's mass or any MuJoCo contact force.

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

from safewalk.percepts import BoxView
from safewalk.scenario import Perception

__all__ = ["BoxObservation", "BoxObserver", "BoxPerception"]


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


class BoxPerception:
    """The boxes as the controller sees them: an observer's noisy pose and twist plus geometry.

    The geometry (the boxes' size) is what a camera sees; masses and contact forces are never
    passed.

    Args:
        observer: Reads the boxes' noisy pose and twist.
        sizes: Footprint edge lengths (n, 2) [m].
        heading: The robot's heading [rad], along which the half depths are measured.
    """

    def __init__(self, observer: BoxObserver, sizes: ArrayLike, heading: float) -> None:
        self._observer = observer
        self._half_sizes = 0.5 * np.asarray(sizes, float).reshape(-1, 2)
        self._sizes = np.asarray(sizes, float).reshape(-1, 2)
        self._heading = float(heading)

    def __call__(self, data: mujoco.MjData) -> BoxView:
        """The boxes at ``data.time``."""
        seen = self._observer.observe(data)
        rel = seen.yaw - self._heading
        sizes = self._sizes
        half = 0.5 * (np.abs(np.cos(rel)) * sizes[:, 0] + np.abs(np.sin(rel)) * sizes[:, 1])
        return BoxView(np.asarray(seen.position), np.asarray(seen.linear_velocity), half,
                       self._half_sizes)
