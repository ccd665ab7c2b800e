"""Cassie's structure as the controller needs it: index maps, constants, kinematics.

Everything here is read from the compiled ``MjModel`` by name, so it holds for any scene built
around the Menagerie Cassie (boxes, sensors and cameras added by ``world`` shift no index the
controller uses: the robot's joints come first).

Frames: world z up, the robot starts facing +x. Legs are ordered ``(left, right)`` and each leg's
motors ``(hip roll, hip yaw, hip pitch, knee, toe)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LEGS = ("left", "right")
MOTOR_JOINTS = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "foot")
SPRING_JOINTS = ("shin", "heel-spring")
PELVIS_BODY = "cassie-pelvis"
HOME_KEYFRAME = "home"
# Point of the foot capsule's centre in the foot body frame [m] (midpoint of its fromto).
FOOT_CENTRE_LOCAL = np.array([0.0084625, 0.041199, 0.0])
FOOT_RADIUS = 0.02
# Number of tabulated knee angles for the rigid (spring-free) tarsus map.
_TARSUS_TABLE_SIZE = 64
# Knee range of the table [rad]: walking stays well inside it; the loop has no solution near the
# knee's joint limits.
_KNEE_TABLE_RANGE = (-2.3, -0.7)


@dataclass(frozen=True)
class LegIndex:
    """Indices of one leg's joints and bodies in the compiled model."""

    motor_dofs: np.ndarray  # (5,) dof addresses of the motor joints
    motor_qpos: np.ndarray  # (5,) qpos addresses of the motor joints
    spring_dofs: np.ndarray  # (2,) shin, heel spring
    spring_qpos: np.ndarray  # (2,)
    knee_qpos: int
    tarsus_qpos: int
    tarsus_dof: int
    foot_body: int
    foot_geom: int
    foot_joint_id: int
    plantar_eq: int  # connect plantar rod <-> foot (one redundant row about the foot axis)
    achilles_eq: int  # connect achilles rod <-> heel spring


class CassieIndex:
    """Index maps and constants of Cassie in a compiled model.

    Args:
        model: A compiled model that contains the Menagerie Cassie.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.pelvis_body = model.body(PELVIS_BODY).id
        self.robot_bodies = self._subtree(self.pelvis_body)
        legs = []
        for side in LEGS:
            jnt = [model.joint(f"{side}-{name}") for name in MOTOR_JOINTS]
            spr = [model.joint(f"{side}-{name}") for name in SPRING_JOINTS]
            foot_body = model.body(f"{side}-foot").id
            foot_geom = next(
                g for g in range(model.ngeom)
                if model.geom_bodyid[g] == foot_body and model.geom_contype[g]
            )
            eqs = {}
            for e in range(model.neq):
                b1 = model.body(model.eq_obj1id[e]).name
                if b1 == f"{side}-plantar-rod":
                    eqs["plantar"] = e
                elif b1 == f"{side}-achilles-rod":
                    eqs["achilles"] = e
            legs.append(LegIndex(
                motor_dofs=np.array([j.dofadr[0] for j in jnt]),
                motor_qpos=np.array([j.qposadr[0] for j in jnt]),
                spring_dofs=np.array([j.dofadr[0] for j in spr]),
                spring_qpos=np.array([j.qposadr[0] for j in spr]),
                knee_qpos=int(model.joint(f"{side}-knee").qposadr[0]),
                tarsus_qpos=int(model.joint(f"{side}-tarsus").qposadr[0]),
                tarsus_dof=int(model.joint(f"{side}-tarsus").dofadr[0]),
                foot_body=foot_body,
                foot_geom=foot_geom,
                foot_joint_id=int(model.joint(f"{side}-foot").id),
                plantar_eq=eqs["plantar"],
                achilles_eq=eqs["achilles"],
            ))
        self.legs: tuple[LegIndex, LegIndex] = (legs[0], legs[1])
        self.motor_dofs = np.concatenate([leg.motor_dofs for leg in self.legs])
        self.motor_qpos = np.concatenate([leg.motor_qpos for leg in self.legs])
        self.spring_dofs = np.concatenate([leg.spring_dofs for leg in self.legs])
        act_dofs = np.array([model.jnt_dofadr[model.actuator_trnid[a, 0]] for a in range(model.nu)])
        if not np.array_equal(act_dofs, self.motor_dofs):
            raise RuntimeError("actuator order does not match the motor joint order")
        self.gear = model.actuator_gear[:, 0].copy()
        self.ctrl_max = model.actuator_ctrlrange[:, 1].copy()
        self.torque_max = self.gear * self.ctrl_max  # joint-side limits [N·m]
        self.robot_geoms = np.array(
            [g for g in range(model.ngeom) if model.geom_bodyid[g] in self.robot_bodies]
        )
        self.foot_geoms = np.array([leg.foot_geom for leg in self.legs])
        self.mass = float(model.body_subtreemass[self.pelvis_body])
        # The robot's dofs come first (the scene adds boxes after it): 0 .. robot_nv - 1.
        robot_dofs = [i for i in range(model.nv)
                      if model.jnt_bodyid[model.dof_jntid[i]] in self.robot_bodies]
        self.robot_nv = len(robot_dofs)
        if robot_dofs != list(range(self.robot_nv)):
            raise RuntimeError("expected the robot's dofs to come first and be contiguous")
        self.home_key = model.key(HOME_KEYFRAME).id

    def _subtree(self, root: int) -> frozenset[int]:
        bodies = {root}
        for b in range(root + 1, self.model.nbody):
            if self.model.body_parentid[b] in bodies:
                bodies.add(b)
        return frozenset(bodies)


class RigidLegMap:
    """Tarsus angle as a function of knee angle with both springs at zero.

    With the shin and heel springs at rest the achilles loop makes the tarsus a function of the
    knee alone. The controller computes the swing foot "as if the springs were at zero" with it,
    which keeps the ~40 Hz spring ringing out of the swing-leg feedback (DESIGN.md 4b item 1).
    The map is solved once by Gauss-Newton on the achilles connect constraint and tabulated.

    Args:
        model: Compiled model holding Cassie.
        index: Its index maps.
    """

    def __init__(self, model: mujoco.MjModel, index: CassieIndex) -> None:
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, index.home_key)
        leg = index.legs[0]
        self.knee = np.linspace(*_KNEE_TABLE_RANGE, _TARSUS_TABLE_SIZE)
        self.tarsus = np.empty_like(self.knee)
        rod_joint = model.joint("left-achilles-rod")
        tarsus_dof = model.joint("left-tarsus").dofadr[0]
        free = np.r_[tarsus_dof, rod_joint.dofadr[0] + np.arange(3)]
        data.qpos[leg.spring_qpos] = 0.0
        home_qpos = data.qpos.copy()
        jac1, jac2 = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        # Sweep outward from the home knee angle, warm-starting each solve from its neighbour:
        # Gauss-Newton on the loop closure only converges from nearby configurations.
        home_knee = home_qpos[leg.knee_qpos]
        start = int(np.searchsorted(self.knee, home_knee))
        for order in (range(start, len(self.knee)), range(start - 1, -1, -1)):
            data.qpos[:] = home_qpos
            for i in order:
                data.qpos[leg.knee_qpos] = self.knee[i]
                for _ in range(30):
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_comPos(model, data)
                    residual, jac = _connect_residual(model, data, leg.achilles_eq, jac1, jac2)
                    if np.linalg.norm(residual) < 1e-10:
                        break
                    step = np.linalg.lstsq(jac[:, free], -residual, rcond=None)[0]
                    dq = np.zeros(model.nv)
                    dq[free] = step
                    mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
                else:
                    raise RuntimeError(f"rigid tarsus map did not converge at knee {self.knee[i]}")
                self.tarsus[i] = data.qpos[leg.tarsus_qpos]

    def __call__(self, knee: float | np.ndarray) -> float | np.ndarray:
        """Rigid tarsus angle(s) [rad] for knee angle(s) [rad] (linear interpolation)."""
        return np.interp(knee, self.knee, self.tarsus)


def _connect_residual(
    model: mujoco.MjModel, data: mujoco.MjData, eq: int, jac1: np.ndarray, jac2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position residual p1 - p2 of a connect equality and its Jacobian (3 x nv)."""
    b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
    p1 = data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 0:3]
    p2 = data.xpos[b2] + data.xmat[b2].reshape(3, 3) @ model.eq_data[eq, 3:6]
    mujoco.mj_jac(model, data, jac1, None, p1, b1)
    mujoco.mj_jac(model, data, jac2, None, p2, b2)
    return p1 - p2, jac1 - jac2
