"""Compiled parts of `CassieBiped.update`: the array algebra between MuJoCo's kinematics calls.

Each control tick the biped turns MuJoCo's body, joint and geom frames into its state arrays.
Done as a dozen small numpy calls this cost more than the MuJoCo calls themselves (Python
overhead per call, not arithmetic), so the array work runs in numba kernels around MuJoCo's
Jacobians and the one ``mj_kinematics`` of the spring-free copy. Inputs are MjData's own
arrays (float64, C-contiguous); outputs are written in place; nothing is allocated.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from safewalk.kernel_types import F1, F2, F3, F8, I1, I8
from safewalk.robots.cassie.constants import KNEE_MOTOR

# Half-width of the central difference of the rigid map in the swing motor Jacobian [rad].
_KNEE_STEP = 1e-4


@numba.njit(cache=True)
def _point(xpos: np.ndarray, xmat: np.ndarray, body: int, local: np.ndarray,
           out: np.ndarray) -> None:
    """A point fixed in a body, in the world frame: x_b + R_b local (written to ``out``)."""
    for i in range(3):
        out[i] = (xpos[body, i] + xmat[body, 3 * i] * local[0] + xmat[body, 3 * i + 1] * local[1]
                  + xmat[body, 3 * i + 2] * local[2])


@numba.njit((F2, F2, F2, F2, F2, F1, I8, I1, I1, I1, F1, I1, I1, I1, F1,
             F1, F2, I1, F2, F2, F2, F2, F1, F1), cache=True)
def measured_state_nb(
    xpos: np.ndarray, xmat: np.ndarray, xanchor: np.ndarray, xaxis: np.ndarray,
    geom_xmat: np.ndarray, efc_j: np.ndarray, nv: int, feet: np.ndarray, foot_joints: np.ndarray,
    foot_geoms: np.ndarray, foot_centre: np.ndarray, achilles_src: np.ndarray,
    achilles_dest: np.ndarray, plantar_src: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
    com_jac: np.ndarray, motor_qpos: np.ndarray, foot_pos: np.ndarray, pivot: np.ndarray,
    foot_line: np.ndarray, holonomic: np.ndarray, com_velocity: np.ndarray,
    motor_q: np.ndarray,
) -> None:
    """The feet, the loop-closure rows, the COM velocity and the motor angles.

    Per leg k: the foot-capsule centre (the point of the foot Jacobians), the pivot (the toe
    joint's anchor), the foot line (the capsule axis, horizontal, normalised). Loop-closure rows
    come from MuJoCo's constraint Jacobian (equality rows first, three per connect, model
    order): the achilles connect's three rows as they are; of the plantar four-bar's three, the
    two orthogonal to the foot-joint axis a, e₁ = normalise(a × h) (h the world x, or y when a
    is near x) and e₂ = a × e₁: the row along a is (nearly) redundant.

    Args:
        xpos: ``MjData.xpos``.
        xmat: ``MjData.xmat``.
        xanchor: ``MjData.xanchor``.
        xaxis: ``MjData.xaxis``.
        geom_xmat: ``MjData.geom_xmat``.
        efc_j: ``MjData.efc_J`` (flat, dense).
        nv: Width of the constraint Jacobian.
        feet: Foot body of each leg.
        foot_joints: Toe joint of each leg.
        foot_geoms: Foot capsule of each leg.
        foot_centre: Capsule centre in the foot body frame (3,) [m].
        achilles_src: Rows of ``efc_J`` of the achilles connects (6,).
        achilles_dest: Their rows in ``holonomic`` (6,).
        plantar_src: First ``efc_J`` row of each plantar connect (2,).
        qpos: The configuration.
        qvel: The velocities.
        com_jac: COM Jacobian (3, nv).
        motor_qpos: qpos address of each motor joint.
        foot_pos: Output foot-capsule centres (2, 3) [m].
        pivot: Output pivots (2, 3) [m].
        foot_line: Output foot lines (2, 3).
        holonomic: Output loop-closure rows (10, nv): per leg 5k … 5k+2 achilles, 5k+3 …
            5k+4 plantar.
        com_velocity: Output COM velocity com_jac q̇ (3,) [m/s].
        motor_q: Output motor joint angles [rad].
    """
    for i in range(3):
        acc = 0.0
        for c in range(nv):
            acc += com_jac[i, c] * qvel[c]
        com_velocity[i] = acc
    for j in range(motor_qpos.shape[0]):
        motor_q[j] = qpos[motor_qpos[j]]
    for k in range(2):
        _point(xpos, xmat, feet[k], foot_centre, foot_pos[k])
        for i in range(3):
            pivot[k, i] = xanchor[foot_joints[k], i]
        g = foot_geoms[k]
        ax, ay = geom_xmat[g, 2], geom_xmat[g, 5]  # the capsule axis: the frame's 3rd column
        norm = math.hypot(ax, ay)
        foot_line[k, 0] = ax / norm
        foot_line[k, 1] = ay / norm
        foot_line[k, 2] = 0.0
    for r in range(achilles_src.shape[0]):
        src = achilles_src[r] * nv
        for c in range(nv):
            holonomic[achilles_dest[r], c] = efc_j[src + c]
    for k in range(2):
        a0, a1, a2 = xaxis[foot_joints[k], 0], xaxis[foot_joints[k], 1], xaxis[foot_joints[k], 2]
        if abs(a0) < 0.9:  # h = x: a × x = (0, a2, −a1)
            e0, e1, e2 = 0.0, a2, -a1
        else:  # h = y: a × y = (−a2, 0, a0)
            e0, e1, e2 = -a2, 0.0, a0
        norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        e0, e1, e2 = e0 / norm, e1 / norm, e2 / norm
        f0, f1, f2 = a1 * e2 - a2 * e1, a2 * e0 - a0 * e2, a0 * e1 - a1 * e0
        base = plantar_src[k] * nv
        for c in range(nv):
            r0 = efc_j[base + c]
            r1 = efc_j[base + nv + c]
            r2 = efc_j[base + 2 * nv + c]
            holonomic[5 * k + 3, c] = e0 * r0 + e1 * r1 + e2 * r2
            holonomic[5 * k + 4, c] = f0 * r0 + f1 * r1 + f2 * r2


@numba.njit((F1, I1, I1, I1, F1, F1, F1), cache=True)
def rigid_qpos_nb(qpos: np.ndarray, spring_qpos: np.ndarray, knee_qpos: np.ndarray,
                  tarsus_qpos: np.ndarray, knee_table: np.ndarray, tarsus_table: np.ndarray,
                  out: np.ndarray) -> None:
    """The configuration with both springs of each leg at zero and the rigid tarsus angle.

    Args:
        qpos: Measured configuration.
        spring_qpos: Addresses of the springs.
        knee_qpos: Addresses of the knees.
        tarsus_qpos: Addresses of the tarsi.
        knee_table: Knee angles of the rigid map [rad], increasing.
        tarsus_table: Tarsus angles of the rigid map at them [rad] (linear interpolation).
        out: Output configuration, same shape as ``qpos``.
    """
    out[:] = qpos
    for i in range(spring_qpos.shape[0]):
        out[spring_qpos[i]] = 0.0
    for k in range(knee_qpos.shape[0]):
        out[tarsus_qpos[k]] = np.interp(qpos[knee_qpos[k]], knee_table, tarsus_table)


@numba.njit((F2, F2, F2, I1, F1, F2, F2), cache=True)
def rigid_feet_nb(xpos: np.ndarray, xmat: np.ndarray, xquat: np.ndarray, feet: np.ndarray,
                  foot_centre: np.ndarray, swing_point: np.ndarray,
                  swing_quat: np.ndarray) -> None:
    """The foot-capsule centres and orientations of the spring-free configuration's kinematics."""
    for k in range(2):
        _point(xpos, xmat, feet[k], foot_centre, swing_point[k])
        for i in range(4):
            swing_quat[k, i] = xquat[feet[k], i]


@numba.njit((F3, F3, F2, F3, F3, F3), cache=True)
def line_foot_rows_nb(foot_jac_pos: np.ndarray, foot_jac_rot: np.ndarray, foot_line: np.ndarray,
                      stance_rows: np.ndarray, roll_rows: np.ndarray,
                      orientation_axes: np.ndarray) -> None:
    """Each line foot's constraint rows, from its Jacobians and its horizontal line direction l.

    Per leg k: ``stance_rows[k]`` (5, nv), the foot point's three position rows, yaw (about
    world z: the angular Jacobian's z row) and pitch about z × l = (−l_y, l_x, 0); the roll
    about the line, lᵀ J_rot, in ``roll_rows[k]`` (1, nv); the yaw and pitch axes themselves in
    ``orientation_axes[k]`` (2, 3). Written in place.
    """
    nv = foot_jac_pos.shape[2]
    for k in range(2):
        l0, l1, l2 = foot_line[k, 0], foot_line[k, 1], foot_line[k, 2]
        for c in range(nv):
            for i in range(3):
                stance_rows[k, i, c] = foot_jac_pos[k, i, c]
            r0, r1, r2 = foot_jac_rot[k, 0, c], foot_jac_rot[k, 1, c], foot_jac_rot[k, 2, c]
            stance_rows[k, 3, c] = r2
            stance_rows[k, 4, c] = r1 * l0 - l1 * r0
            roll_rows[k, 0, c] = l0 * r0 + l1 * r1 + l2 * r2
        orientation_axes[k, 0, 0], orientation_axes[k, 0, 1], orientation_axes[k, 0, 2] = (
            0.0, 0.0, 1.0)
        orientation_axes[k, 1, 0], orientation_axes[k, 1, 1], orientation_axes[k, 1, 2] = (
            -l1, l0, 0.0)


@numba.njit((F2, I1, I8, F8, F1, F1, F2), cache=True)
def swing_motor_jacobian_nb(foot_jac: np.ndarray, motor_dofs: np.ndarray, tarsus_dof: int,
                            knee: float, knee_table: np.ndarray, tarsus_table: np.ndarray,
                            out: np.ndarray) -> None:
    """Foot-point Jacobian w.r.t. a leg's motors, the tarsus following the knee (3, 5).

    ``J_m = J[:, motors]`` with ``s J[:, tarsus]`` added to the knee column, s = d tarsus /
    d knee of the rigid map (tabulated, interpolated linearly as ``np.interp`` does) by the
    central difference (τ(k + h) − τ(k − h)) / 2h, h = 1e-4 rad.

    Args:
        foot_jac: Position Jacobian of the foot point (3, nv).
        motor_dofs: Dof of each of the leg's motors (5,), the knee at ``KNEE_MOTOR``.
        tarsus_dof: Dof of the leg's tarsus.
        knee: Knee angle [rad].
        knee_table: Knee angles of the rigid map (m,) [rad], increasing.
        tarsus_table: Rigid tarsus angle at each (m,) [rad].
        out: Receives J_m (3, 5).

    Raises:
        ValueError: Mismatched shapes or a dof outside the Jacobian.
    """
    n_dof = foot_jac.shape[1]
    if (foot_jac.shape[0] != 3 or knee_table.shape != tarsus_table.shape
            or motor_dofs.shape[0] <= KNEE_MOTOR or not 0 <= tarsus_dof < n_dof
            or out.shape != (3, motor_dofs.shape[0])):
        raise ValueError("swing_motor_jacobian_nb: mismatched shapes or dofs")
    for c in range(motor_dofs.shape[0]):
        dof = motor_dofs[c]
        if not 0 <= dof < n_dof:
            raise ValueError("swing_motor_jacobian_nb: motor dof outside the Jacobian")
        for r in range(3):
            out[r, c] = foot_jac[r, dof]
    ends = np.interp(np.array([knee + _KNEE_STEP, knee - _KNEE_STEP]), knee_table, tarsus_table)
    slope = (ends[0] - ends[1]) / (2 * _KNEE_STEP)
    for r in range(3):
        out[r, KNEE_MOTOR] += slope * foot_jac[r, tarsus_dof]
