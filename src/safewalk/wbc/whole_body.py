"""The whole-body controller: task rows of the gait's outputs → projection IK, feed-forward, gains.

Each control tick it stacks the task rows ξ of the current mode with the constraint rows J_h the
robot holds (its holonomic loops, the joints it treats as rigid, the stance foot or feet), and
solves the projection IK and the gravity feed-forward in one compiled call
(``safewalk.wbc.kernels.wbc_solve_nb``). The joint PD then tracks q^d + q̇^d (t − t_tick) with
the feed-forward torque at the simulation rate.

Outputs, single support (``single_support``): pelvis x, y held at their measured values (zero
error, the measured velocity: the underactuated LIP directions must not be "corrected" through
the stance leg, ``docs/design.md`` §5.2) and the COM height; the
pelvis orientation (roll, pitch, yaw = heading); the swing foot's tracked point and its
orientation rows (a line foot's roll left free). The paper's stance-hip-yaw output is replaced by
pelvis yaw (the same degree of freedom in single support, named in the world frame); its
stance-foot-pitch output is dropped because the contact rows of the null space already fix it.
The feed-forward holds all six stance-foot rows (the IK rows plus the robot's extra rows, a line
foot's roll) and gives the passive motors no torque.

Double support (``double_support``, the starting shift): the COM position and the pelvis
orientation, both feet's contact rows; the feed-forward uses only the three force rows of each
foot (no ground moments), with a larger singular-value cut-off: with the motors and springs
locked a robot on two feet can still roll about the line between them (``docs/design.md``
§5.10). Standing at rest, the feed-forward holds prescribed foot forces instead, which place
the centre of pressure where the capture-point law asks (§5.11).

The IK error on the COM height and pelvis orientation rows is damped, e + T_d (ξ̇ᵈ − ξ̇): the
joint-side damping cannot see motion of the springs, so without it the body bounces on them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.biped import LEFT, RIGHT, Biped
from safewalk.config import GainsConfig, TaskConfig
from safewalk.gait.scheduler import SwingReference
from safewalk.geometry import GRAVITY, HeadingFrame, quat_mul, yaw_quat
from safewalk.wbc.kernels import wbc_solve_nb
from safewalk.wbc.tasks import pelvis_rows_nb, single_support_rows_nb

IK_RCOND = 1e-4
"""Relative singular-value cut-off of the IK's rank check."""
FF_RCOND_SINGLE = 1e-6
"""Relative cut-off of the feed-forward least squares in single support."""
FF_RCOND_DOUBLE = 1e-3
"""Relative cut-off in double support, above the near-singular roll about the foot line."""

class JointTargets(NamedTuple):
    """What the joint PD tracks until the next control tick.

    Attributes:
        q_des: Motor joint position reference (nu,) [rad].
        qdot_des: Motor joint velocity reference (nu,) [rad/s].
        tau_ff: Feed-forward joint torque (nu,) [N·m].
        kp: Joint stiffness (nu,) [N·m/rad].
        kd: Joint damping (nu,) [N·m·s/rad].
        ik_rank: Rank of the projected task Jacobian.
        swing_error: Distance of the swing foot point from its reference [m] (0 in double
            support).
    """

    q_des: NDArray[np.float64]
    qdot_des: NDArray[np.float64]
    tau_ff: NDArray[np.float64]
    kp: NDArray[np.float64]
    kd: NDArray[np.float64]
    ik_rank: int
    swing_error: float


class WholeBodyController:
    """Projection IK, gravity feed-forward and the PD gains of each leg's role.

    Args:
        robot: The robot.
        task: Task-space damping of the IK error.
        gains: Joint PD gains per leg role (stance, swing, double support).
        frame: The heading frame (the desired pelvis yaw; feet turned with it).
        com_height: COM height above the floor to hold in single support [m].
        ground_height: Height of the floor [m].
    """

    def __init__(self, robot: Biped, task: TaskConfig, gains: GainsConfig,
                 frame: HeadingFrame, com_height: float, ground_height: float) -> None:
        self.robot = robot
        self.task = task
        self.com_height = com_height
        self.ground_height = ground_height
        self._pelvis_quat = np.zeros(4)
        self._foot_quat = np.zeros((2, 4))
        self.set_heading(frame.yaw)  # sets ``frame`` too
        # Full-length gains of each combination of leg roles (left, right).
        role = {"stance": (gains.stance_kp, gains.stance_kd),
                "swing": (gains.swing_kp, gains.swing_kd),
                "double": (gains.double_kp, gains.double_kd)}
        self._gains = {}
        for roles in (("double", "double"), ("stance", "swing"), ("swing", "stance")):
            kp, kd = np.zeros(robot.nu), np.zeros(robot.nu)
            for leg, name in enumerate(roles):
                kp[robot.leg_motors(leg)] = role[name][0]
                kd[robot.leg_motors(leg)] = role[name][1]
            self._gains[roles] = (kp, kd)
        # Single-support rows, filled in place every tick.
        nv = robot.nv
        n_orient = robot.foot_orientation_rows(LEFT).shape[0]
        self._n_task = 9 + n_orient
        self._task = np.zeros((self._n_task, nv))
        self._error = np.zeros(self._n_task)
        self._velocity = np.zeros(self._n_task)
        # Double-support rows: COM position (0–2), pelvis orientation (3–5).
        self._double_task = np.zeros((6, nv))
        self._no_rows = np.zeros((0, nv))
        self._lip_stiffness = GRAVITY / com_height  # λ² [1/s²]
        self._double_error = np.zeros(6)
        self._double_velocity = np.zeros(6)
        self._n_holonomic = robot.holonomic_rows.shape[0]
        self._n_closure = self._n_holonomic + robot.frozen_rows.shape[0]
        n_contact = robot.contact_rows(LEFT).shape[0]
        self._constraints = np.zeros((self._n_closure + n_contact, nv))

    def set_heading(self, yaw: float) -> None:
        """Face ``yaw`` [rad]: the desired pelvis and swing-foot orientations.

        The pelvis level at that yaw, each foot flat and turned with it from its home
        orientation (the swing foot's target; a stance foot keeps its own).
        """
        self.frame = HeadingFrame.from_yaw(yaw)
        self._pelvis_quat[:] = yaw_quat(yaw)
        for leg in (LEFT, RIGHT):
            self._foot_quat[leg] = quat_mul(self._pelvis_quat, self.robot.foot_home_quat[leg])

    def double_support(self, com: NDArray[np.float64], com_velocity: NDArray[np.float64],
                       left_share: float | None = None) -> JointTargets:
        """Both feet on the floor: track a COM position and velocity reference (world) [m, m/s].

        Args:
            com: COM position reference, world (3,) [m].
            com_velocity: COM velocity reference, world (3,) [m/s].
            left_share: The share α of the load the left foot should carry, the right 1 − α:
                the feed-forward then holds prescribed foot forces f_L = α f, f_R = (1 − α) f,
                f = (m λ² (c − p), m g) with p their centre of pressure (below), balancing
                ``c − J_Lᵀ f_L − J_Rᵀ f_R`` on the closure alone; None: the feet's force rows
                join the closure and the least-norm torques decide the loads.
        """
        robot = self.robot
        task_jac, error, velocity = self._double_task, self._double_error, self._double_velocity
        task_jac[0:3] = robot.com_jac
        error[0:3] = com - robot.com
        error[2] += self.task.com_height_damping_time * (com_velocity[2] - robot.com_velocity[2])
        velocity[0:3] = com_velocity
        pelvis_rows_nb(self._pelvis_quat, robot.pelvis_quat, robot.pelvis_jac_rot, robot.qvel,
                       self.task.pelvis_damping_time, task_jac, error, 3)
        constraints = np.vstack((robot.holonomic_rows, robot.frozen_rows,
                                 robot.contact_rows(LEFT), robot.contact_rows(RIGHT)))
        left, right = robot.foot_jac_pos[LEFT], robot.foot_jac_pos[RIGHT]
        if left_share is None:
            # Feed-forward in double support: the closure and 3 force rows per foot (no ground
            # moments).
            return self._solve(task_jac, error, velocity, constraints,
                               np.vstack((left, right)), False, robot.passive_motors(None),
                               FF_RCOND_DOUBLE, ("double", "double"), 0.0)
        # The centre of pressure: across the heading where the share places it, on the segment
        # p = α p_L + (1 − α) p_R; along the heading under the COM, clipped to the soles (a
        # line foot bears load anywhere along its sole). The LIP's horizontal ground force
        # there, m λ² (c − p), is shared like the weight.
        frame = self.frame
        pressure = frame.to_local(left_share * robot.pivot[LEFT][:2]
                                  + (1.0 - left_share) * robot.pivot[RIGHT][:2])
        com = frame.to_local(robot.com[:2])
        feet = (frame.to_local(robot.pivot[LEFT][:2])[0], frame.to_local(robot.pivot[RIGHT][:2])[0])
        reach = robot.foot_half_length
        pressure[0] = min(max(com[0], min(feet) - reach), max(feet) + reach)
        force = np.empty(3)
        force[:2] = robot.mass * self._lip_stiffness * frame.to_world(com - pressure)
        force[2] = robot.mass * GRAVITY
        bias = robot.bias - (left.T @ (left_share * force) + right.T @ ((1.0 - left_share) * force))
        return self._solve(task_jac, error, velocity, constraints, self._no_rows, False,
                           robot.passive_motors(None), FF_RCOND_DOUBLE, ("double", "double"),
                           0.0, bias)

    def single_support(self, stance: int, swing: SwingReference) -> JointTargets:
        """One foot on the floor: pelvis, COM height and the swing foot (module docstring)."""
        robot = self.robot
        leg = swing.swing
        task_jac, error, velocity = self._task, self._error, self._velocity
        task = self.task
        swing_error = single_support_rows_nb(
            self._pelvis_quat, robot.pelvis_quat, robot.pelvis_jac_pos, robot.pelvis_jac_rot,
            robot.qvel, robot.com_jac, robot.com[2], robot.com_velocity[2],
            self.ground_height + self.com_height, task.com_height_damping_time,
            task.pelvis_damping_time, swing.position, swing.velocity, robot.swing_point[leg],
            self._foot_quat[leg], robot.swing_quat[leg], robot.foot_orientation_rows(leg),
            robot.foot_jac_pos[leg], robot.foot_jac_rot[leg], task_jac, error, velocity)
        constraints, closure = self._constraints, self._n_closure
        constraints[0:self._n_holonomic] = robot.holonomic_rows
        constraints[self._n_holonomic:closure] = robot.frozen_rows
        robot.contact_rows(stance, out=constraints[closure:])
        roles = ("stance", "swing") if stance == LEFT else ("swing", "stance")
        return self._solve(task_jac, error, velocity, constraints,
                           robot.feedforward_extra_rows(stance), True,
                           robot.passive_motors(stance), FF_RCOND_SINGLE, roles, swing_error)

    def _solve(self, task_jac: NDArray[np.float64], error: NDArray[np.float64],
               velocity: NDArray[np.float64], constraints: NDArray[np.float64],
               ff_rows: NDArray[np.float64], ff_extends_ik: bool,
               passive: NDArray[np.bool_], ff_rcond: float, roles: tuple[str, str],
               swing_error: float, bias: NDArray[np.float64] | None = None) -> JointTargets:
        """Projection IK and gravity feed-forward in one compiled call (``wbc.kernels``).

        The closure rows (loops and locked springs) come first in ``constraints``, the contact
        rows after them; only the robot's dofs take part. ``bias`` replaces the robot's bias
        forces in the feed-forward balance (prescribed contact forces moved into it).
        """
        robot = self.robot
        dq, qdot, rank, tau_ff = wbc_solve_nb(
            constraints, self._n_closure, task_jac, error, velocity, IK_RCOND, ff_rows,
            ff_extends_ik, robot.motor_dofs, robot.bias if bias is None else bias, passive,
            ff_rcond, robot.robot_nv)
        motors = robot.motor_dofs
        kp, kd = self._gains[roles]
        return JointTargets(robot.motor_q + dq[motors], qdot[motors], tau_ff, kp, kd, rank,
                            swing_error)
