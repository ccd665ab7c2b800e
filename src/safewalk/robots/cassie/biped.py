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

import math

import mujoco
import numba
import numpy as np

from safewalk.robots.cassie.constants import (
    FOOT_CENTRE_LOCAL,
    FOOT_HALF_LENGTH,
    FOOT_RADIUS,
    KNEE_MOTOR,
    LEG_NAMES,
    TOE_MOTOR,
    TOUCH_THRESHOLD_N,
)
from safewalk.robots.cassie.index import CassieIndex
from safewalk.robots.cassie.rigid import RigidLegMap

_MOTORS_PER_LEG = 5
# Foot centre to the front end of the line foot along the foot line [m].
_FOOT_FRONT_OFFSET = FOOT_HALF_LENGTH + FOOT_RADIUS
# Knee step of the central difference of the rigid tarsus map [rad].
_KNEE_STEP = 1e-4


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

    def __init__(self, model: mujoco.MjModel) -> None:
        index = CassieIndex(model)
        self.model = model
        self.index = index
        self.rigid_map = RigidLegMap(model, index)
        self._rigid = mujoco.MjData(model)
        self._data: mujoco.MjData | None = None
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
        self._foot_bodies = np.array([leg.foot_body for leg in legs])
        self._foot_joints = np.array([leg.foot_joint_id for leg in legs])
        self._foot_geoms = np.array([leg.foot_geom for leg in legs])
        self._spring_qpos = np.concatenate([leg.spring_qpos for leg in legs])
        self._tarsus_qpos = np.array([leg.tarsus_qpos for leg in legs])
        self._knee_qpos = np.array([leg.knee_qpos for leg in legs])
        # holonomic_rows layout per leg k: rows 5k..5k+2 achilles, 5k+3..5k+4 plantar (projected).
        self._achilles_dest = np.concatenate([5 * k + np.arange(3) for k in range(2)])
        self._achilles_src = np.concatenate([3 * leg.achilles_eq + np.arange(3) for leg in legs])
        self._plantar_src = [3 * leg.plantar_eq + np.arange(3) for leg in legs]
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

        Written with index arrays over both legs at once: this runs every control tick and
        Python overhead per numpy call dominates the arithmetic.
        """
        m, idx = self.model, self.index
        self._data = data
        self.time = float(data.time)
        self.qvel = data.qvel
        self.bias = data.qfrc_bias
        self.motor_q = data.qpos[idx.motor_qpos]
        self.pelvis_xy = data.qpos[0:2]
        self.pelvis_quat = data.qpos[3:7]
        self._touch = data.sensordata[self._touch_adr]
        mujoco.mj_jacSubtreeCom(m, data, self.com_jac, idx.pelvis_body)
        self.com[:] = data.subtree_com[idx.pelvis_body]
        self.com_velocity = self.com_jac @ data.qvel
        mujoco.mj_jacBody(m, data, self.pelvis_jac_pos, self.pelvis_jac_rot, idx.pelvis_body)
        feet = self._foot_bodies
        self.foot_pos[:] = data.xpos[feet] + data.xmat[feet].reshape(2, 3, 3) @ FOOT_CENTRE_LOCAL
        self.pivot[:] = data.xanchor[self._foot_joints]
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
        self.holonomic_rows[self._achilles_dest] = efc[self._achilles_src]
        foot_axes = data.xaxis[self._foot_joints]
        for k in range(2):
            self.holonomic_rows[5 * k + 3:5 * k + 5] = (_orthonormal_complement(foot_axes[k])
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
        self.swing_point[:] = (rigid.xpos[feet]
                               + rigid.xmat[feet].reshape(2, 3, 3) @ FOOT_CENTRE_LOCAL)
        self.swing_quat[:] = rigid.xquat[feet]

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

    def feedforward_extra_rows(self, leg: int) -> np.ndarray:
        """The roll about the foot line, (1, nv): with it the feed-forward holds all six rows."""
        return (self.foot_line[leg] @ self.foot_jac_rot[leg])[None, :]

    def foot_orientation_rows(self, leg: int) -> np.ndarray:
        """Yaw and pitch axes (2, 3) for a foot's orientation task (roll left free).

        Yaw about world z; pitch about z × line = (−line_y, line_x, 0), the axis
        :meth:`contact_rows` uses too.
        """
        line = self.foot_line[leg]
        return np.array(((0.0, 0.0, 1.0), (-line[1], line[0], 0.0)))

    def passive_motors(self, stance: int | None) -> np.ndarray:
        """The stance toe in single support; no motor in double support."""
        return self._passive[2 if stance is None else stance]

    def foot_front(self, leg: int) -> np.ndarray:
        """The front end of the line foot, world x, y (2,) [m]."""
        return self.swing_point[leg][:2] + _FOOT_FRONT_OFFSET * self.foot_line[leg][:2]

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


@numba.njit(cache=True)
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


def _orthonormal_complement(axis: np.ndarray) -> np.ndarray:
    """Two unit rows (2, 3) orthogonal to the unit vector ``axis`` and to each other.

    e₁ = normalise(a × h) with h the world x (or y, if a is near x), e₂ = a × e₁; scalar
    arithmetic, since this runs twice per control tick.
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
