"""MuJoCo-side kinematics for the whole-body controller: task values and Jacobians.

``CassieKinematics.update(data)`` reads one ``MjData`` after ``mj_step1`` (positions,
``cdof``, ``qfrc_bias`` current) and fills preallocated arrays: COM, pelvis orientation, the
feet (measured, and "rigid" with both springs of a leg at zero), the loop-closure and frozen-spring
constraint rows, and the stance-foot rows. The math on them lives in ``safewalk.wbc``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from safewalk.robot.cassie import FOOT_CENTRE_LOCAL, CassieIndex, RigidLegMap


def quat_error(q_des: np.ndarray, q: np.ndarray) -> np.ndarray:
    """World-frame rotation vector e with R(q_des) = exp([e]×) R(q) [rad]."""
    local = np.zeros(3)
    mujoco.mju_subQuat(local, q_des, q)  # log(q⁻¹ q_des), in the frame of q
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    return mat.reshape(3, 3) @ local


def yaw_quat(yaw: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation by ``yaw`` about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_yaw(q: np.ndarray) -> float:
    """Yaw angle [rad] of a quaternion (heading of the body x axis in the world xy plane)."""
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class CassieKinematics:
    """Task values and Jacobians of Cassie for the projection IK and the feed-forward.

    Args:
        model: Compiled scene holding Cassie.
        index: Its index maps.
    """

    def __init__(self, model: mujoco.MjModel, index: CassieIndex) -> None:
        self.model = model
        self.index = index
        self.rigid_map = RigidLegMap(model, index)
        self._rigid = mujoco.MjData(model)
        nv = model.nv
        self.nv = nv
        self.com = np.zeros(3)
        self.com_jac = np.zeros((3, nv))
        self.pelvis_jac_rot = np.zeros((3, nv))
        self.pelvis_jac_pos = np.zeros((3, nv))
        self.foot_pos = np.zeros((2, 3))  # measured foot-centre positions (world)
        self.ankle_pos = np.zeros((2, 3))  # toe-joint anchors: the pivot of a passive ankle
        self.rigid_foot_pos = np.zeros((2, 3))  # with that leg's springs at zero
        self.rigid_foot_quat = np.zeros((2, 4))
        self.foot_jac_pos = np.zeros((2, 3, nv))
        self.foot_jac_rot = np.zeros((2, 3, nv))
        self.foot_line = np.zeros((2, 3))  # horizontal unit direction of each line foot
        self.loop_jac = np.zeros((10, nv))
        self.spring_jac = np.zeros((4, nv))
        self.spring_jac[np.arange(4), index.spring_dofs] = 1.0
        # The controller reads the loop closures from efc_J: the model must hold exactly the
        # four connects, use a dense constraint Jacobian, and put them first.
        if model.neq != 4 or np.any(model.eq_type != mujoco.mjtEq.mjEQ_CONNECT):
            raise RuntimeError("expected exactly the four Cassie connect equalities")
        if mujoco.mj_isSparse(model):
            raise RuntimeError("CassieKinematics needs a dense constraint Jacobian")
        self._n_connect_rows = 3 * model.neq
        legs = index.legs
        self._foot_bodies = np.array([leg.foot_body for leg in legs])
        self._foot_joints = np.array([leg.foot_joint_id for leg in legs])
        self._foot_geoms = np.array([leg.foot_geom for leg in legs])
        self._spring_qpos = np.concatenate([leg.spring_qpos for leg in legs])
        self._tarsus_qpos = np.array([leg.tarsus_qpos for leg in legs])
        self._knee_qpos = np.array([leg.knee_qpos for leg in legs])
        # loop_jac layout per leg k: rows 5k..5k+2 achilles, 5k+3..5k+4 plantar (projected).
        self._achilles_dest = np.concatenate([5 * k + np.arange(3) for k in range(2)])
        self._achilles_src = np.concatenate([3 * leg.achilles_eq + np.arange(3) for leg in legs])
        self._plantar_src = [3 * leg.plantar_eq + np.arange(3) for leg in legs]
        # Home orientation of each foot: the desired foot frame is this rotated by the heading.
        home = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, home, index.home_key)
        mujoco.mj_kinematics(model, home)
        self.foot_home_quat = np.array([home.xquat[leg.foot_body] for leg in index.legs])
        # Horizontal offset from the ankle (toe-joint axis) to the foot centre of a flat foot
        # facing +x, per leg [m]: swing targets are planned for the ankle, tracked at the centre.
        self.ankle_to_centre = np.array([
            (home.xpos[leg.foot_body] + home.xmat[leg.foot_body].reshape(3, 3) @ FOOT_CENTRE_LOCAL
             - home.xanchor[leg.foot_joint_id])[:2] for leg in index.legs])

    def update(self, data: mujoco.MjData) -> None:
        """Recompute every task value and Jacobian from ``data`` (after ``mj_step1``).

        Written with index arrays over both legs at once: this runs at the planner rate and
        Python overhead per numpy call dominates the arithmetic.
        """
        m, idx = self.model, self.index
        mujoco.mj_jacSubtreeCom(m, data, self.com_jac, idx.pelvis_body)
        self.com[:] = data.subtree_com[idx.pelvis_body]
        mujoco.mj_jacBody(m, data, self.pelvis_jac_pos, self.pelvis_jac_rot, idx.pelvis_body)
        feet = self._foot_bodies
        self.foot_pos[:] = data.xpos[feet] + data.xmat[feet].reshape(2, 3, 3) @ FOOT_CENTRE_LOCAL
        self.ankle_pos[:] = data.xanchor[self._foot_joints]
        for k in range(2):
            mujoco.mj_jac(m, data, self.foot_jac_pos[k], self.foot_jac_rot[k],
                          self.foot_pos[k], feet[k])
        axes = data.geom_xmat[self._foot_geoms][:, 2::3]  # capsule axes (third column), (2, 3)
        self.foot_line[:, :2] = axes[:, :2] / np.hypot(axes[:, 0], axes[:, 1])[:, None]
        # Loop-closure rows straight from MuJoCo's constraint Jacobian (equality rows come first
        # in efc_J, three per connect, in model order). Achilles loop: all three rows. Plantar
        # four-bar: the row along the foot-joint axis is (nearly) redundant, so keep the two
        # rows orthogonal to that axis.
        efc = data.efc_J[:self._n_connect_rows * self.nv].reshape(self._n_connect_rows, self.nv)
        self.loop_jac[self._achilles_dest] = efc[self._achilles_src]
        foot_axes = data.xaxis[self._foot_joints]
        for k in range(2):
            self.loop_jac[5 * k + 3:5 * k + 5] = (_orthonormal_complement(foot_axes[k])
                                                  @ efc[self._plantar_src[k]])
        self._rigid_feet(data)

    def _rigid_feet(self, data: mujoco.MjData) -> None:
        """Foot poses with each leg's springs at zero (tarsus from the rigid knee map)."""
        rigid = self._rigid
        rigid.qpos[:] = data.qpos
        rigid.qpos[self._spring_qpos] = 0.0
        rigid.qpos[self._tarsus_qpos] = self.rigid_map(data.qpos[self._knee_qpos])
        mujoco.mj_kinematics(self.model, rigid)
        feet = self._foot_bodies
        self.rigid_foot_pos[:] = (rigid.xpos[feet]
                                  + rigid.xmat[feet].reshape(2, 3, 3) @ FOOT_CENTRE_LOCAL)
        self.rigid_foot_quat[:] = rigid.xquat[feet]

    def foot_contact_rows(self, leg: int, full: bool, out: np.ndarray | None = None
                          ) -> np.ndarray:
        """Stance-foot constraint rows.

        Args:
            leg: 0 left, 1 right.
            full: True for all six rows (position and rotation, used by the single-support
                feed-forward); False for the five IK rows: position, yaw, and pitch about the
                horizontal axis normal to the foot line (roll about the line foot stays free).
            out: Optional array of shape (6, nv) or (5, nv) to fill (avoids an allocation in
                the planner loop).

        Returns:
            Rows of shape (6, nv) or (5, nv).
        """
        rows = out if out is not None else np.empty((6 if full else 5, self.nv))
        rows[0:3] = self.foot_jac_pos[leg]
        rot = self.foot_jac_rot[leg]
        if full:
            rows[3:6] = rot
        else:
            # Yaw: the world-z row; pitch: about z × line = (−line_y, line_x, 0).
            line = self.foot_line[leg]
            rows[3] = rot[2]
            np.multiply(rot[1], line[0], out=rows[4])
            rows[4] -= line[1] * rot[0]
        return rows

    def foot_orientation_rows(self, leg: int) -> np.ndarray:
        """Yaw and pitch axes (2, 3) for a foot's orientation task (roll left free).

        Yaw about world z; pitch about z × line = (−line_y, line_x, 0), the axis
        :meth:`foot_contact_rows` uses too.
        """
        line = self.foot_line[leg]
        return np.array(((0.0, 0.0, 1.0), (-line[1], line[0], 0.0)))


def _orthonormal_complement(axis: np.ndarray) -> np.ndarray:
    """Two unit rows (2, 3) orthogonal to the unit vector ``axis`` and to each other.

    e₁ = normalise(a × h) with h the world x (or y, if a is near x), e₂ = a × e₁; scalar
    arithmetic, since this runs twice per planner tick.
    """
    ax, ay, az = float(axis[0]), float(axis[1]), float(axis[2])
    if abs(ax) < 0.9:  # h = x: a × x = (0, az, −ay)
        e1 = (0.0, az, -ay)
    else:  # h = y: a × y = (−az, 0, ax)
        e1 = (-az, 0.0, ax)
    norm = math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    e1 = (e1[0] / norm, e1[1] / norm, e1[2] / norm)
    e2 = (ay * e1[2] - az * e1[1], az * e1[0] - ax * e1[2], ax * e1[1] - ay * e1[0])
    return np.array((e1, e2))
