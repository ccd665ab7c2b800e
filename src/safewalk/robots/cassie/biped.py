"""Cassie as a `safewalk.biped.Biped`: task values, Jacobians and constraint rows from MjData.

``CassieBiped.update(data)`` reads one ``MjData`` after ``mj_step1`` (positions, ``cdof``,
``qfrc_bias`` current) and fills preallocated arrays: COM, pelvis, the feet (measured, and
"rigid" with both springs of a leg at zero), the loop-closure and frozen-spring rows. What Cassie
is to the controller:

* **H-LIP pivot**: the ankle (toe-joint anchor). With the stance toe passive the ground force
  passes through it.
* **Tracked swing point**: the foot-capsule centre computed with that leg's springs at zero
  (the tarsus from the rigid knee map): the nearly undamped springs ring at ~40 Hz after
  lift-off, and feeding the measured deflection back through the knee makes it chatter
  (``docs/design.md`` §5.1).
* **Holonomic rows**: the four loop closures (achilles rod, plantar rod per leg), 10 rows: each
  plantar four-bar connect has one row along the foot-joint axis that is redundant and dropped.
* **Frozen rows**: the shin and heel springs, held rigid by the controller (4 rows).
* **Line feet**: one capsule per foot, so a stance foot holds 5 rows in the IK (position, yaw,
  pitch; roll about the foot line free) and the single-support feed-forward adds the roll row.
* **Passive toe**: the stance toe takes no feed-forward torque.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safewalk.robots.cassie.constants import (
    FOOT_CENTRE_LOCAL,
    FOOT_HALF_LENGTH,
    FOOT_RADIUS,
    LEG_NAMES,
    TOE_MOTOR,
    TOUCH_THRESHOLD_N,
)
from safewalk.robots.cassie.index import CassieIndex
from safewalk.robots.cassie.kernels import (
    line_foot_rows_nb,
    measured_state_nb,
    rigid_feet_nb,
    rigid_qpos_nb,
    swing_motor_jacobian_nb,
)
from safewalk.robots.cassie.rigid import RigidLegMap

_MOTORS_PER_LEG = 5
# Foot centre to the front end of the line foot along the foot line [m].
_FOOT_FRONT_OFFSET = FOOT_HALF_LENGTH + FOOT_RADIUS


class CassieBiped:
    """Cassie in a compiled scene, seen as a `Biped` (the arrays of the protocol and more).

    Args:
        model: Compiled scene holding the Menagerie Cassie, with a dense constraint Jacobian
            and the foot touch sensors of ``safewalk.robots.cassie.scene``.

    Attributes:
        index: Cassie's index maps.
        rigid_map: Tarsus as a function of knee with the springs at zero.
        foot_pos: Measured foot-centre positions (2, 3) [m] (the point of ``foot_jac_pos``).

    Raises:
        RuntimeError: The model does not hold exactly Cassie's four connects, or its
            constraint Jacobian is sparse (the loop rows are read from ``efc_J``).
    """

    name = "cassie"
    foot_radius = FOOT_RADIUS
    foot_half_length = _FOOT_FRONT_OFFSET

    def __init__(self, model: mujoco.MjModel) -> None:
        index = CassieIndex(model)
        self.model = model
        self.index = index
        self.rigid_map = RigidLegMap(model, index)
        self._rigid = mujoco.MjData(model)
        self._rigid_views = (self._rigid.qpos, self._rigid.xpos, self._rigid.xmat,
                             self._rigid.xquat)
        self._data: mujoco.MjData | None = None
        # The arrays of ``_data`` that `update` reads, taken once per data object.
        self._views: tuple[np.ndarray, ...] = ()
        nv = model.nv
        self.nv = nv
        self.robot_nv = index.robot_nv
        self.nu = model.nu
        self.mass = index.mass
        self.motor_qpos = index.motor_qpos.astype(np.int64)
        self.motor_dofs = index.motor_dofs.astype(np.int64)
        self.gear = index.gear
        self.ctrl_max = index.ctrl_max
        self.time = 0.0
        self.qvel = np.zeros(nv)
        self.bias = np.zeros(nv)
        self.motor_q = np.zeros(self.nu)
        self.pelvis_xy = np.zeros(2)
        self.pelvis_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.com = np.zeros(3)
        self.com_jac = np.zeros((3, nv))
        self.com_velocity = np.zeros(3)
        self.pelvis_jac_rot = np.zeros((3, nv))
        self.pelvis_jac_pos = np.zeros((3, nv))
        self.foot_pos = np.zeros((2, 3))
        self.pivot = np.zeros((2, 3))  # toe-joint anchors: the pivot of a passive ankle
        self.swing_point = np.zeros((2, 3))  # foot centres with that leg's springs at zero
        self.swing_quat = np.zeros((2, 4))
        self.foot_jac_pos = np.zeros((2, 3, nv))
        self.foot_jac_rot = np.zeros((2, 3, nv))
        self.foot_line = np.zeros((2, 3))  # horizontal unit direction of each line foot
        self.holonomic_rows = np.zeros((10, nv))
        self.frozen_rows = np.zeros((4, nv))
        self.frozen_rows[np.arange(4), index.spring_dofs] = 1.0
        self._touch = np.zeros(2)
        # Per leg, refilled by each update: the five stance rows, the roll row and the axes of
        # the foot orientation task (`line_foot_rows_nb`).
        self._stance_rows = np.zeros((2, 5, nv))
        self._roll_rows = np.zeros((2, 1, nv))
        self._orientation_axes = np.zeros((2, 2, 3))
        self._mass_matrix = np.zeros((nv, nv))
        self._motor_jac = np.zeros((2, 3, _MOTORS_PER_LEG))
        if model.neq != 4 or np.any(model.eq_type != mujoco.mjtEq.mjEQ_CONNECT):
            raise RuntimeError("expected exactly the four Cassie connect equalities")
        if mujoco.mj_isSparse(model):
            raise RuntimeError("CassieBiped needs a dense constraint Jacobian")
        self._n_connect_rows = 3 * model.neq
        legs = index.legs
        self._touch_adr = np.array([int(model.sensor_adr[model.sensor(f"{side}-foot-touch").id])
                                    for side in LEG_NAMES])
        # Index arrays as int64, the type the compiled kernels take (MuJoCo's are int32).
        self._foot_bodies = np.array([leg.foot_body for leg in legs], dtype=np.int64)
        self._foot_joints = np.array([leg.foot_joint_id for leg in legs], dtype=np.int64)
        self._foot_geoms = np.array([leg.foot_geom for leg in legs], dtype=np.int64)
        self._spring_qpos = np.concatenate([leg.spring_qpos for leg in legs]).astype(np.int64)
        self._tarsus_qpos = np.array([leg.tarsus_qpos for leg in legs], dtype=np.int64)
        self._knee_qpos = np.array([leg.knee_qpos for leg in legs], dtype=np.int64)
        # holonomic_rows layout per leg k: rows 5k..5k+2 achilles, 5k+3..5k+4 plantar (projected
        # on the two directions orthogonal to the foot-joint axis). Rows of efc_J: 3 per connect.
        self._achilles_dest = np.concatenate([5 * k + np.arange(3) for k in range(2)]).astype(
            np.int64)
        self._achilles_src = np.concatenate([3 * leg.achilles_eq + np.arange(3)
                                             for leg in legs]).astype(np.int64)
        self._plantar_src = np.array([3 * leg.plantar_eq for leg in legs], dtype=np.int64)
        # Passive toe per stance leg; no passive motor in double support.
        self._passive = np.zeros((3, self.nu), bool)
        for leg in range(2):
            self._passive[leg, _MOTORS_PER_LEG * leg + TOE_MOTOR] = True
        # Home orientation of each foot: the desired foot frame is this rotated by the heading.
        home = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, home, index.home_key)
        mujoco.mj_kinematics(model, home)
        self.foot_home_quat = np.array([home.xquat[leg.foot_body] for leg in legs])
        # Horizontal offset from the ankle (toe-joint axis) to the foot centre of a flat foot
        # facing +x, per leg [m]: swing targets are planned for the ankle, tracked at the centre.
        self.pivot_to_point = np.array([
            (home.xpos[leg.foot_body] + home.xmat[leg.foot_body].reshape(3, 3) @ FOOT_CENTRE_LOCAL
             - home.xanchor[leg.foot_joint_id])[:2] for leg in legs])

    def update(self, data: mujoco.MjData) -> None:
        """Recompute every state array from ``data`` (after ``mj_step1``).

        MuJoCo's Jacobian calls, then the array work in two compiled kernels around the
        kinematics of the spring-free copy (``robots.cassie.kernels``).
        """
        m, idx = self.model, self.index
        if data is not self._data:
            # MjData's arrays keep their buffers for the life of the data: one view each per
            # data suffices (not efc_J, whose size follows the active constraints).
            self._data = data
            self._views = (data.qpos, data.qvel, data.qfrc_bias, data.sensordata,
                           data.subtree_com, data.xpos, data.xmat, data.xanchor, data.xaxis,
                           data.geom_xmat)
        qpos, qvel, bias, sensordata, subtree_com, xpos, xmat, xanchor, xaxis, geom_xmat = (
            self._views)
        self.time = float(data.time)
        self.qvel = qvel
        self.bias = bias
        self.pelvis_xy = qpos[0:2]
        self.pelvis_quat = qpos[3:7]
        self._touch = sensordata[self._touch_adr]
        mujoco.mj_jacSubtreeCom(m, data, self.com_jac, idx.pelvis_body)
        self.com[:] = subtree_com[idx.pelvis_body]
        mujoco.mj_jacBody(m, data, self.pelvis_jac_pos, self.pelvis_jac_rot, idx.pelvis_body)
        measured_state_nb(
            xpos, xmat, xanchor, xaxis, geom_xmat, data.efc_J, self.nv, self._foot_bodies,
            self._foot_joints, self._foot_geoms, FOOT_CENTRE_LOCAL, self._achilles_src,
            self._achilles_dest, self._plantar_src, qpos, qvel, self.com_jac, self.motor_qpos,
            self.foot_pos, self.pivot, self.foot_line, self.holonomic_rows, self.com_velocity,
            self.motor_q)
        for k in range(2):
            mujoco.mj_jac(m, data, self.foot_jac_pos[k], self.foot_jac_rot[k],
                          self.foot_pos[k], self._foot_bodies[k])
        line_foot_rows_nb(self.foot_jac_pos, self.foot_jac_rot, self.foot_line,
                          self._stance_rows, self._roll_rows, self._orientation_axes)
        # The swing feet with each leg's springs at zero (tarsus from the rigid knee map).
        rigid_qpos, rigid_xpos, rigid_xmat, rigid_xquat = self._rigid_views
        rigid_qpos_nb(qpos, self._spring_qpos, self._knee_qpos, self._tarsus_qpos,
                      self.rigid_map.knee, self.rigid_map.tarsus, rigid_qpos)
        mujoco.mj_kinematics(m, self._rigid)
        rigid_feet_nb(rigid_xpos, rigid_xmat, rigid_xquat, self._foot_bodies, FOOT_CENTRE_LOCAL,
                      self.swing_point, self.swing_quat)

    def touching(self, leg: int) -> bool:
        """Whether the foot's touch sensor (under its sole) reads more than the threshold."""
        return bool(self._touch[leg] > TOUCH_THRESHOLD_N)

    def leg_motors(self, leg: int) -> slice:
        """One leg's five motors (hip roll, hip yaw, hip pitch, knee, toe)."""
        return slice(_MOTORS_PER_LEG * leg, _MOTORS_PER_LEG * leg + _MOTORS_PER_LEG)

    def contact_rows(self, leg: int, *, full: bool = False,
                     out: np.ndarray | None = None) -> np.ndarray:
        """Stance-foot constraint rows.

        Args:
            leg: 0 left, 1 right.
            full: True for all six rows (position and rotation, the single-support
                feed-forward's); False for the five IK rows: position, yaw, and pitch about the
                horizontal axis normal to the foot line (roll about the line foot stays free).
            out: Optional array of shape (6, nv) or (5, nv) to fill.

        Returns:
            Rows of shape (6, nv) or (5, nv): ``out``; else a new array (``full``) or the five
            rows' buffer, refilled by each update.
        """
        if not full:
            rows = self._stance_rows[leg]
            if out is None:
                return rows
            out[:] = rows
            return out
        rows = out if out is not None else np.empty((6, self.nv))
        rows[0:3] = self.foot_jac_pos[leg]
        rows[3:6] = self.foot_jac_rot[leg]
        return rows

    def feedforward_extra_rows(self, leg: int) -> np.ndarray:
        """The roll about the foot line, (1, nv): with it the feed-forward holds all six rows.

        A buffer refilled by each update.
        """
        return self._roll_rows[leg]

    def foot_orientation_rows(self, leg: int) -> np.ndarray:
        """Yaw and pitch axes (2, 3) for a foot's orientation task (roll left free).

        Yaw about world z; pitch about z × line = (−line_y, line_x, 0), the axis
        :meth:`contact_rows` uses too. A buffer refilled by each update.
        """
        return self._orientation_axes[leg]

    def passive_motors(self, stance: int | None) -> np.ndarray:
        """The stance toe in single support; no motor in double support."""
        return self._passive[2 if stance is None else stance]

    def foot_front(self, leg: int) -> np.ndarray:
        """The front end of the line foot, world x, y (2,) [m]."""
        # On Python floats: numpy's per-call overhead on 2-vectors costs more than the math.
        x, y, _ = self.swing_point[leg].tolist()
        line_x, line_y, _ = self.foot_line[leg].tolist()
        return np.array([x + _FOOT_FRONT_OFFSET * line_x, y + _FOOT_FRONT_OFFSET * line_y])

    def swing_motor_jacobian(self, leg: int) -> np.ndarray:
        """Foot-point Jacobian w.r.t. the leg's motors (3, 5), a buffer refilled by each call.

        The knee column includes the tarsus it drives through the achilles rod, at the slope
        d tarsus / d knee of the rigid map.
        """
        indices, rigid, out = self.index.legs[leg], self.rigid_map, self._motor_jac[leg]
        swing_motor_jacobian_nb(self.foot_jac_pos[leg], indices.motor_dofs, indices.tarsus_dof,
                                float(self._state.qpos[indices.knee_qpos]), rigid.knee,
                                rigid.tarsus, out)
        return out

    def mass_matrix(self) -> np.ndarray:
        """Joint-space inertia of the robot's dofs, from ``mj_fullM`` at the last update."""
        mujoco.mj_fullM(self.model, self._state, self._mass_matrix)
        n = self.robot_nv
        return self._mass_matrix[:n, :n]

    def applied_forces(self) -> np.ndarray:
        """Motor and passive (spring, damper) generalised forces on the robot's dofs."""
        data, n = self._state, self.robot_nv
        return data.qfrc_actuator[:n] + data.qfrc_passive[:n]

    @property
    def _state(self) -> mujoco.MjData:
        if self._data is None:
            raise RuntimeError("CassieBiped.update must be called before reading the state")
        return self._data
