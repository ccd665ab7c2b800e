"""Index maps of Cassie in a compiled scene: joints, dofs, bodies, geoms and loop closures.

Everything is read from the compiled ``MjModel`` by name, so it holds for any scene built around
the Menagerie Cassie (obstacles, sensors and cameras added after it shift no index used here:
the robot's joints come first).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from safewalk.robots.base import RobotLayout
from safewalk.robots.cassie.constants import (
    HOME_KEYFRAME,
    LEG_NAMES,
    MOTOR_JOINTS,
    PELVIS_BODY,
    SPRING_JOINTS,
)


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

    Raises:
        RuntimeError: The actuators are not in motor-joint order, or the robot's dofs do not
            come first.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.pelvis_body = model.body(PELVIS_BODY).id
        self.robot_bodies = self._subtree(self.pelvis_body)
        legs = []
        for side in LEG_NAMES:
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
                motor_dofs=np.array([j.dofadr[0] for j in jnt], dtype=np.int64),
                motor_qpos=np.array([j.qposadr[0] for j in jnt], dtype=np.int64),
                spring_dofs=np.array([j.dofadr[0] for j in spr], dtype=np.int64),
                spring_qpos=np.array([j.qposadr[0] for j in spr], dtype=np.int64),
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
        # Motor-side limits: the model's ctrlrange, or the force range it becomes when the
        # motors are PD servos (safewalk.robots.servos).
        self.ctrl_max = np.where(model.actuator_forcelimited, model.actuator_forcerange[:, 1],
                                 model.actuator_ctrlrange[:, 1])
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

    @property
    def layout(self) -> RobotLayout:
        """The robot-independent part: what the world and the runner use."""
        return RobotLayout(self.pelvis_body, self.robot_bodies, self.robot_geoms,
                           self.foot_geoms, self.robot_nv, self.home_key, self.torque_max)

    def _subtree(self, root: int) -> frozenset[int]:
        bodies = {root}
        for b in range(root + 1, self.model.nbody):
            if self.model.body_parentid[b] in bodies:
                bodies.add(b)
        return frozenset(bodies)
