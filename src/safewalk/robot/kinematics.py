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

WORLD_Z = np.array([0.0, 0.0, 1.0])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ~25 µs a call in the 1 kHz loop)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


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
        self.foot_quat = np.zeros((2, 4))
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
        """Recompute every task value and Jacobian from ``data`` (after ``mj_step1``)."""
        m, idx = self.model, self.index
        efc = data.efc_J[:self._n_connect_rows * self.nv].reshape(self._n_connect_rows, self.nv)
        mujoco.mj_jacSubtreeCom(m, data, self.com_jac, idx.pelvis_body)
        self.com[:] = data.subtree_com[idx.pelvis_body]
        mujoco.mj_jacBody(m, data, self.pelvis_jac_pos, self.pelvis_jac_rot, idx.pelvis_body)
        row = 0
        for k, leg in enumerate(idx.legs):
            body = leg.foot_body
            xmat = data.xmat[body].reshape(3, 3)
            self.foot_pos[k] = data.xpos[body] + xmat @ FOOT_CENTRE_LOCAL
            self.foot_quat[k] = data.xquat[body]
            self.ankle_pos[k] = data.xanchor[leg.foot_joint_id]
            mujoco.mj_jac(m, data, self.foot_jac_pos[k], self.foot_jac_rot[k],
                          self.foot_pos[k], body)
            axis = data.geom_xmat[leg.foot_geom].reshape(3, 3)[:, 2]
            norm = math.hypot(axis[0], axis[1])
            self.foot_line[k] = (axis[0] / norm, axis[1] / norm, 0.0)
            # Loop-closure rows straight from MuJoCo's constraint Jacobian (equality rows come
            # first in efc_J, three per connect, in model order). Achilles loop: all three
            # rows. Plantar four-bar: the row along the foot-joint axis is (nearly) redundant,
            # so keep the two rows orthogonal to that axis.
            self.loop_jac[row:row + 3] = efc[3 * leg.achilles_eq:3 * leg.achilles_eq + 3]
            basis = _orthonormal_complement(data.xaxis[leg.foot_joint_id])
            self.loop_jac[row + 3:row + 5] = basis @ efc[3 * leg.plantar_eq:3 * leg.plantar_eq + 3]
            row += 5
        self._rigid_feet(data)

    def _rigid_feet(self, data: mujoco.MjData) -> None:
        """Foot poses with each leg's springs at zero (tarsus from the rigid knee map)."""
        rigid = self._rigid
        rigid.qpos[:] = data.qpos
        for leg in self.index.legs:
            rigid.qpos[leg.spring_qpos] = 0.0
            rigid.qpos[leg.tarsus_qpos] = self.rigid_map(data.qpos[leg.knee_qpos])
        mujoco.mj_kinematics(self.model, rigid)
        for k, leg in enumerate(self.index.legs):
            body = leg.foot_body
            xmat = rigid.xmat[body].reshape(3, 3)
            self.rigid_foot_pos[k] = rigid.xpos[body] + xmat @ FOOT_CENTRE_LOCAL
            self.rigid_foot_quat[k] = rigid.xquat[body]

    def foot_contact_rows(self, leg: int, full: bool) -> np.ndarray:
        """Stance-foot constraint rows.

        Args:
            leg: 0 left, 1 right.
            full: True for all six rows (position and rotation, used by the single-support
                feed-forward); False for the five IK rows: position, yaw, and pitch about the
                horizontal axis normal to the foot line (roll about the line foot stays free).

        Returns:
            Rows of shape (6, nv) or (5, nv).
        """
        if full:
            return np.vstack((self.foot_jac_pos[leg], self.foot_jac_rot[leg]))
        pitch_axis = cross3(WORLD_Z, self.foot_line[leg])
        rot = np.vstack((WORLD_Z, pitch_axis)) @ self.foot_jac_rot[leg]
        return np.vstack((self.foot_jac_pos[leg], rot))

    def foot_orientation_rows(self, leg: int) -> np.ndarray:
        """Yaw and pitch axes (2, 3) for a foot's orientation task (roll left free)."""
        return np.vstack((WORLD_Z, cross3(WORLD_Z, self.foot_line[leg])))


def _orthonormal_complement(axis: np.ndarray) -> np.ndarray:
    """Two unit rows (2, 3) orthogonal to the unit vector ``axis`` and to each other."""
    helper = _X_AXIS if abs(axis[0]) < 0.9 else _Y_AXIS
    e1 = cross3(axis, helper)
    e1 /= math.sqrt(e1 @ e1)
    return np.vstack((e1, cross3(axis, e1)))


_X_AXIS = np.array([1.0, 0.0, 0.0])
_Y_AXIS = np.array([0.0, 1.0, 0.0])
