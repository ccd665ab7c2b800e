"""The controller's view of the boxes: noisy pose and twist, and their footprint geometry.

This is the only path from the simulated boxes to the controller (``docs/design.md`` §1): it
reads each box's free joint (pose and twist) and nothing else, so the controller never sees a
box's mass or any MuJoCo contact force.

MuJoCo conventions used here (checked against ``mj_objectVelocity`` in
``tests/test_perception.py``): a free joint's ``qpos`` is ``[p, q]``, the body origin in the
world frame and the body→world unit quaternion ``(w, x, y, z)``; its ``qvel`` is ``[v, ω_b]``,
the linear velocity of the body origin in the WORLD frame and the angular velocity in the
BODY frame. Nothing in the controller uses a box's spin beyond its yaw, so ``ω_b`` is not read.

Frames: world, ``z`` up. A box body's origin is its centre (the scene gives each box one
centred geom), so "position" is the box centre.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.kernel_types import F1, F1_RO, F2, F8, I1
from safewalk.percepts import BoxView
from safewalk.scenario import Perception

__all__ = ["BoxObservation", "BoxObserver", "BoxPerception"]


@numba.njit((F1, F1, I1, I1, F2, F1), cache=True)
def box_states_nb(qpos: NDArray[np.float64], qvel: NDArray[np.float64],
                  qpos_adr: NDArray[np.intp], dof_adr: NDArray[np.intp],
                  normals: NDArray[np.float64],
                  sigma: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every box's noisy position and velocity, and the two arguments of its yaw.

    Per box i, with free-joint ``qpos = [p, q]`` and ``qvel = [v, ω_b]`` and the noise
    ``ε_ik = normals[i, k] σ_k`` on the channels (x, y, vx, vy, yaw): the position p + (ε_0,
    ε_1, 0), the velocity v + (ε_2, ε_3, 0), and the yaw arguments ``2(wz + xy)`` and
    ``1 − 2(y² + z²)`` of the quaternion q̂ = q/‖q‖
    normalised as ``mju_normalize4`` does (left alone within 1e-15 of unit length, ``(1, 0, 0,
    0)`` below 1e-15). The yaw itself is left to ``np.arctan2``, whose vectorised float64 loop
    rounds differently from the C library's ``atan2``.

    Args:
        qpos: The simulation's ``qpos``.
        qvel: The simulation's ``qvel``.
        qpos_adr: First ``qpos`` entry of each box's free joint (n,).
        dof_adr: First ``qvel`` entry of each box's free joint (n,).
        normals: Standard normal draws (n, 5).
        sigma: Standard deviation of each channel (5,).

    Returns:
        ``(states, yaw_args)``: ``states`` (2, n, 3) holds the positions [m] and the
        velocities [m/s], world frame; ``yaw_args`` (2, n) the numerator and denominator of
        each box's yaw.

    Raises:
        ValueError: Mismatched shapes or an address outside ``qpos`` or ``qvel``.
    """
    n = qpos_adr.shape[0]
    if dof_adr.shape[0] != n or normals.shape != (n, 5) or sigma.shape[0] != 5:
        raise ValueError("box_states_nb: mismatched shapes")
    states = np.empty((2, n, 3))
    yaw_args = np.empty((2, n))
    for i in range(n):
        a, b = qpos_adr[i], dof_adr[i]
        if not (0 <= a and a + 7 <= qpos.shape[0] and 0 <= b and b + 3 <= qvel.shape[0]):
            raise ValueError("box_states_nb: free-joint address outside qpos or qvel")
        for k in range(3):
            states[0, i, k] = qpos[a + k]
            states[1, i, k] = qvel[b + k]
        for k in range(2):
            states[0, i, k] += normals[i, k] * sigma[k]
            states[1, i, k] += normals[i, 2 + k] * sigma[2 + k]
        w, x, y, z = qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]
        norm = math.sqrt((w * w + x * x) + (y * y + z * z))
        if norm < 1e-15:
            w, x, y, z = 1.0, 0.0, 0.0, 0.0
        elif abs(norm - 1.0) > 1e-15:
            inverse = 1.0 / norm
            w, x, y, z = w * inverse, x * inverse, y * inverse, z * inverse
        yaw_args[0, i] = 2.0 * (w * z + x * y)
        yaw_args[1, i] = 1.0 - 2.0 * (y * y + z * z)
    return states, yaw_args


@numba.njit((F1, F2, F1), cache=True)
def noisy_yaw_nb(yaw: NDArray[np.float64], normals: NDArray[np.float64],
                 sigma: NDArray[np.float64]) -> NDArray[np.float64]:
    """The yaw plus its noise ``normals[:, 4] σ_4``, wrapped to [−π, π) after the noise [rad].

    Args:
        yaw: Yaw of each box (n,) [rad].
        normals: The standard normal draws of :func:`box_states_nb` (n, 5).
        sigma: Standard deviation of each channel (5,).

    Raises:
        ValueError: Mismatched shapes.
    """
    n = yaw.shape[0]
    if normals.shape != (n, 5) or sigma.shape[0] != 5:
        raise ValueError("noisy_yaw_nb: mismatched shapes")
    out = np.empty(n)
    for i in range(n):
        out[i] = (yaw[i] + normals[i, 4] * sigma[4] + math.pi) % (2.0 * math.pi) - math.pi
    return out


@numba.njit((F1_RO, F8, F2), cache=True)
def half_depths_nb(yaw: NDArray[np.float64], heading: float,
                   sizes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Half extent of each box footprint along the heading [m].

    A footprint of edges (a, b) turned by ψ − heading = θ spans ``(|cos θ| a + |sin θ| b)``
    along the heading.

    Args:
        yaw: Yaw of each box (n,) [rad].
        heading: The heading [rad].
        sizes: Footprint edge lengths (n, 2) [m].

    Raises:
        ValueError: Mismatched shapes.
    """
    n = yaw.shape[0]
    if sizes.shape != (n, 2):
        raise ValueError("half_depths_nb: mismatched shapes")
    out = np.empty(n)
    for i in range(n):
        rel = yaw[i] - heading
        out[i] = 0.5 * (abs(math.cos(rel)) * sizes[i, 0] + abs(math.sin(rel)) * sizes[i, 1])
    return out


class BoxObservation(NamedTuple):
    """What the controller knows about all boxes at one instant (arrays are read-only).

    A named tuple: cheap to build at every control tick.

    Attributes:
        position: ``(n, 3)`` box centres [m], world frame.
        yaw: ``(n,)`` rotation of each box about world ``z`` [rad], in ``[-π, π)``: the
            heading of the box's x axis, ``atan2(2(wz + xy), 1 − 2(y² + z²))`` (the ZYX yaw,
            exact for an upright box).
        linear_velocity: ``(n, 3)`` velocity of each box centre [m/s], world frame.
        time: Simulation time of the observation [s].
    """

    position: NDArray[np.float64]
    yaw: NDArray[np.float64]
    linear_velocity: NDArray[np.float64]
    time: float


class BoxObserver:
    """Reads the boxes' pose and twist from the simulation and adds Gaussian sensor noise.

    Noise (independent, zero-mean, standard deviations from ``noise``; the meaning of
    :class:`safewalk.scenario.Perception`): ``position_noise_m`` on the centre's x and y,
    ``velocity_noise_mps`` on vx and vy, ``yaw_noise_rad`` on the yaw. The vertical components
    are exact: boxes rest on a known floor. Every call draws the same number of normal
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
        self._qpos_adr = np.array(qpos_adr, dtype=np.intp)
        self._dof_adr = np.array(dof_adr, dtype=np.intp)
        self._n = len(box_bodies)
        # σ for the 5 noisy channels per box: x, y, vx, vy, yaw.
        self._sigma = np.array([noise.position_noise_m, noise.position_noise_m,
                                noise.velocity_noise_mps, noise.velocity_noise_mps,
                                noise.yaw_noise_rad])
        self._rng = rng
        # The draws of one call, refilled in place (the observation copies what it needs).
        self._normals = np.empty((self._n, 5))

    def observe(self, data: mujoco.MjData) -> BoxObservation:
        """One noisy observation of every box at ``data.time``.

        Args:
            data: Simulation state; only ``qpos``, ``qvel`` and ``time`` are read.

        Returns:
            The observation; its arrays are fresh copies, read-only.
        """
        normals = self._rng.standard_normal(out=self._normals)
        states, yaw_args = box_states_nb(data.qpos, data.qvel, self._qpos_adr, self._dof_adr,
                                         normals, self._sigma)
        yaw = noisy_yaw_nb(np.arctan2(yaw_args[0], yaw_args[1]), normals, self._sigma)
        # Views of a read-only array are read-only: one flag for both (n, 3) arrays.
        states.setflags(write=False)
        yaw.setflags(write=False)
        return BoxObservation(states[0], yaw, states[1], float(data.time))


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
        self._sizes = np.array(sizes, dtype=float).reshape(-1, 2)
        self._half_sizes = 0.5 * self._sizes
        self._heading = float(heading)

    def __call__(self, data: mujoco.MjData) -> BoxView:
        """The boxes at ``data.time``."""
        seen = self._observer.observe(data)
        return BoxView(seen.position, seen.linear_velocity,
                       half_depths_nb(seen.yaw, self._heading, self._sizes), self._half_sizes,
                       seen.yaw)
