"""Compiled assembly of the whole-body controller's task rows (the outputs ξ and their errors).

The rows of each tick are a few products and differences of the robot's Jacobians and frames;
done as numpy calls on 3-vectors they cost more in Python overhead than the IK itself, so they
are filled here in place by numba kernels. The orientation error is the world-frame rotation
vector e with R(q_des) = exp([e]×) R(q) (`quat_error_nb`, checked against MuJoCo's
``mju_subQuat`` in ``tests/test_wbc_tasks.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from safewalk.kernel_types import F1, F2, F8, I8


@numba.njit(cache=True)
def quat_error_nb(q_des: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """World-frame rotation vector e with R(q_des) = exp([e]×) R(q) [rad], written to ``out``.

    With d = q⁻¹ ⊗ q_des = (cos(θ/2), sin(θ/2) n) the error in the frame of q, the local
    rotation vector is θ n, θ = 2 atan2(‖d_xyz‖, d_w) wrapped to (−π, π], rotated into the
    world by R(q). Quaternions are (w, x, y, z), unit.
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    a0, a1, a2, a3 = q_des[0], q_des[1], q_des[2], q_des[3]
    # d = conj(q) ⊗ q_des
    d0 = w * a0 + x * a1 + y * a2 + z * a3
    d1 = w * a1 - x * a0 - y * a3 + z * a2
    d2 = w * a2 + x * a3 - y * a0 - z * a1
    d3 = w * a3 - x * a2 + y * a1 - z * a0
    norm = math.sqrt(d1 * d1 + d2 * d2 + d3 * d3)
    if norm < 1e-15:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        return
    angle = 2.0 * math.atan2(norm, d0)
    if angle > math.pi:
        angle -= 2.0 * math.pi
    scale = angle / norm
    l0, l1, l2 = d1 * scale, d2 * scale, d3 * scale
    out[0] = ((1 - 2 * (y * y + z * z)) * l0 + 2 * (x * y - w * z) * l1
              + 2 * (x * z + w * y) * l2)
    out[1] = (2 * (x * y + w * z) * l0 + (1 - 2 * (x * x + z * z)) * l1
              + 2 * (y * z - w * x) * l2)
    out[2] = (2 * (x * z - w * y) * l0 + 2 * (y * z + w * x) * l1
              + (1 - 2 * (x * x + y * y)) * l2)


@numba.njit(cache=True)
def _rotation_rate(jac_rot: np.ndarray, qvel: np.ndarray, i: int) -> float:
    acc = 0.0
    for c in range(qvel.shape[0]):
        acc += jac_rot[i, c] * qvel[c]
    return acc


@numba.njit((F1, F1, F2, F1, F8, F2, F1, I8), cache=True)
def pelvis_rows_nb(q_des: np.ndarray, q: np.ndarray, jac_rot: np.ndarray, qvel: np.ndarray,
                   damping_time: float, task: np.ndarray, error: np.ndarray,
                   row: int) -> None:
    """Pelvis orientation rows ``row … row+2``: J_rot and the damped error e − T_d ω [rad]."""
    quat_error_nb(q_des, q, error[row:row + 3])
    for i in range(3):
        error[row + i] -= damping_time * _rotation_rate(jac_rot, qvel, i)
        task[row + i, :] = jac_rot[i, :]


@numba.njit((F1, F1, F2, F2, F1, F2, F8, F8, F8, F8,
             F8, F1, F1, F1, F1, F1, F2, F2, F2, F2, F1, F1), cache=True)
def single_support_rows_nb(
    pelvis_quat_des: np.ndarray, pelvis_quat: np.ndarray, pelvis_jac_pos: np.ndarray,
    pelvis_jac_rot: np.ndarray, qvel: np.ndarray, com_jac: np.ndarray, com_z: float,
    com_vz: float, com_z_des: float, com_damping_time: float, pelvis_damping_time: float,
    swing_des: np.ndarray, swing_vel_des: np.ndarray, swing_point: np.ndarray,
    foot_quat_des: np.ndarray, foot_quat: np.ndarray, foot_axes: np.ndarray,
    foot_jac_pos: np.ndarray, foot_jac_rot: np.ndarray, task: np.ndarray, error: np.ndarray,
    velocity: np.ndarray,
) -> float:
    """Fill the single-support task rows in place; return the swing foot's position error [m].

    Rows: pelvis x, y held where they are (0–1: zero error, the measured velocity), COM height
    (2: e = z_des − z − T_d ż), pelvis orientation (3–5: e − T_d ω), swing-foot point (6–8:
    e = p_des − p, velocity p̊_des), swing-foot orientation about ``foot_axes`` (9–: axesᵀ e).
    Units: m, rad; velocities m/s, rad/s.

    Args:
        pelvis_quat_des: Desired pelvis orientation (4,).
        pelvis_quat: Measured pelvis orientation (4,).
        pelvis_jac_pos: Pelvis origin Jacobian (3, nv).
        pelvis_jac_rot: Pelvis angular Jacobian (3, nv).
        qvel: Generalised velocities (nv,).
        com_jac: COM Jacobian (3, nv).
        com_z: COM height [m].
        com_vz: COM vertical velocity [m/s].
        com_z_des: Desired COM height [m].
        com_damping_time: T_d of the COM-height row [s].
        pelvis_damping_time: T_d of the pelvis rows [s].
        swing_des: Swing point reference (3,) [m].
        swing_vel_des: Its velocity (3,) [m/s].
        swing_point: Measured swing point (3,) [m].
        foot_quat_des: Desired swing-foot orientation (4,).
        foot_quat: Measured swing-foot orientation (4,).
        foot_axes: Axes of the foot's orientation task (k, 3).
        foot_jac_pos: Swing-foot point Jacobian (3, nv).
        foot_jac_rot: Swing-foot angular Jacobian (3, nv).
        task: Output task Jacobian (9 + k, nv).
        error: Output task error (9 + k,).
        velocity: Output task velocity (9 + k,).
    """
    nv = qvel.shape[0]
    for i in range(2):
        error[i] = 0.0
        acc = 0.0
        for c in range(nv):
            acc += pelvis_jac_pos[i, c] * qvel[c]
        velocity[i] = acc
        task[i, :] = pelvis_jac_pos[i, :]
    error[2] = com_z_des - com_z - com_damping_time * com_vz
    velocity[2] = 0.0
    task[2, :] = com_jac[2, :]
    pelvis_rows_nb(pelvis_quat_des, pelvis_quat, pelvis_jac_rot, qvel, pelvis_damping_time,
                   task, error, 3)
    swing_error_sq = 0.0
    for i in range(3):
        velocity[3 + i] = 0.0
        e = swing_des[i] - swing_point[i]
        error[6 + i] = e
        swing_error_sq += e * e
        velocity[6 + i] = swing_vel_des[i]
        task[6 + i, :] = foot_jac_pos[i, :]
    rot = np.empty(3)
    quat_error_nb(foot_quat_des, foot_quat, rot)
    for a in range(foot_axes.shape[0]):
        x0, x1, x2 = foot_axes[a, 0], foot_axes[a, 1], foot_axes[a, 2]
        error[9 + a] = x0 * rot[0] + x1 * rot[1] + x2 * rot[2]
        velocity[9 + a] = 0.0
        for c in range(nv):
            task[9 + a, c] = (x0 * foot_jac_rot[0, c] + x1 * foot_jac_rot[1, c]
                              + x2 * foot_jac_rot[2, c])
    return math.sqrt(swing_error_sq)
