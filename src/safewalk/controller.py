"""The walking controller: H-LIP stepping + projection IK + joint PD with gravity feed-forward.

One ``WalkingController`` drives Cassie in a ``Scene``. Call order per simulation step (the
controller sees the current kinematics with no second forward pass, DESIGN.md 4b item 8):
``mj_step1`` → ``controller.step(data)`` (writes ``data.ctrl``) → ``mj_step2``.

Rates: the joint PD runs every simulation step (``rates.pd_hz``); stepping, IK and feed-forward
run at ``rates.planner_hz``. Between planner ticks the PD holds q^d + q̇^d (t − t_plan) and the
last feed-forward torque.

Gait: after a double-support shift of the COM onto the first stance foot's P2 mid-stance point,
the robot walks in single support (T_DSP = 0 by default), switching stance at the end of the
step or once past ``swing.early_touchdown_phase`` when the swing foot's touch sensor fires. The
step length per plane is the H-LIP law u = u^H + K (x̂⁻ − x^H), re-planned every planner tick
on the pre-impact state x̂⁻ predicted in closed form over the time left in the step. With the
``cbf-dob`` method a disturbance observer per plane (``safewalk.gait.dob``) adds a correction to
each step before the step-length clamps (``_step_lengths``).

Outputs (single support, 11 rows): pelvis x, y held at their measured values (zero error,
measured velocity: the underactuated LIP directions must not be "corrected" through the stance
leg, DESIGN.md 4b item 2) and COM height; pelvis orientation (roll, pitch, yaw = heading);
swing-foot position and its yaw and pitch (roll about the line foot left free). The paper's
stance-hip-yaw output is replaced by pelvis yaw (the same degree of freedom in single support,
named in the world frame so the heading needs no hip-angle bookkeeping); its stance-foot-pitch
output is dropped because the stance-foot pitch is already fixed by the contact rows of the
null space. The H-LIP pivot is the stance ankle (the passive toe joint), and probing (optional)
superimposes a poke on a swing (``safewalk.estimation.probe``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from safewalk.config import ControllerConfig, DobConfig
from safewalk.estimation.online import (
    DerivativeFilter,
    OnlineEstimator,
    contact_force_from_residual,
)
from safewalk.estimation.probe import ProbePlanner, ProbeTarget
from safewalk.gait.dob import StateDob, StepObserver, VelocityDob
from safewalk.gait.hlip import (
    HlipModel,
    StepPlanner,
    lqr_gain,
    mid_stance_offset,
    p1_orbit,
    p2_orbit,
)
from safewalk.gait.swing import SwingTrajectory, poke_profile
from safewalk.navigation import Navigator
from safewalk.robot.cassie import FOOT_RADIUS
from safewalk.robot.kinematics import CassieKinematics, quat_error, yaw_quat
from safewalk.safety.planner import PlannerStep, SafetyPlanner
from safewalk.wbc.kernels import joint_pd_nb, wbc_solve_nb
from safewalk.world.scene import Scene

LEFT, RIGHT = 0, 1

FAULT_LAYERS = ("physics", "perception", "navigation", "safety", "gait", "wbc")
"""Where a `ControlFault` can be detected, in the order data flows through a planner tick."""


class ControlFault(RuntimeError):
    """A layer produced, or was handed, a non-finite value: the episode cannot go on.

    Checked at the layer boundaries on every planner tick (about 9 µs per 1 ms tick, measured,
    some 2-3 % of the control loop), so a NaN is named where it first appears instead of
    surfacing as a NaN torque, a solver error or a silently reset simulation further down.

    Attributes:
        layer: One of `FAULT_LAYERS`: ``physics`` (the simulated robot state), ``perception``
            (the perceived boxes), ``navigation`` (the desired velocity), ``safety`` (the CBF
            planner's command), ``gait`` (the H-LIP step, DOB correction included), ``wbc``
            (the IK targets and the feed-forward torque).
        message: What was non-finite.
    """

    def __init__(self, layer: str, message: str) -> None:
        super().__init__(f"{layer}: {message}")
        self.layer = layer
        self.message = message


def _require_finite(layer: str, what: str, value: np.ndarray | Sequence[float]) -> None:
    """Raise `ControlFault` for ``layer`` unless every entry of ``value`` is finite."""
    if not np.isfinite(value).all():
        raise ControlFault(layer, f"non-finite {what}: {np.asarray(value).tolist()}")


@dataclass(frozen=True)
class BoxView:
    """What the controller perceives of the boxes (positions and geometry, never mass).

    Attributes:
        positions: Box centres, world (n, 3) [m].
        velocities: Box linear velocities, world (n, 3) [m/s].
        half_depths: Half extent of each box footprint along the heading (n,) [m].
        half_sizes: Half edge lengths of each footprint (n, 2) [m].
    """

    positions: np.ndarray
    velocities: np.ndarray
    half_depths: np.ndarray
    half_sizes: np.ndarray


BoxSource = Callable[[mujoco.MjData], BoxView]
# Height of the (flat) floor [m]: a fact of the world, not of a foot that may not have landed.
FLOOR_HEIGHT = 0.0
# Duration of the initial double-support COM shift [s] (DESIGN.md 4b item 5).
SHIFT_DURATION = 0.6
# Touch-sensor force above which a foot counts as on the floor [N].
TOUCH_THRESHOLD = 10.0
# Relative singular-value cut-offs: IK rank check; feed-forward in single and double support
# (DESIGN.md 4d: the double-support matrix has a near-singular roll mode about the foot line).
IK_RCOND = 1e-4
FF_RCOND_SINGLE = 1e-6
FF_RCOND_DOUBLE = 1e-3
# Low-pass cut-off of the joint accelerations of the inverse-dynamics force estimate [Hz].
ACCELERATION_CUTOFF_HZ = 40.0
# Foot centre to the front end of the line foot: capsule half-length 0.08 + radius [m].
FOOT_FRONT_OFFSET = 0.08 + FOOT_RADIUS
# Swing phases between which a probing poke leaves and rejoins the swing path.
POKE_WINDOW = (0.15, 1.0)


@dataclass
class GaitState:
    """Where the gait is (part of the controller's state, logged by the runner).

    Attributes:
        mode: ``"shift"`` (initial double support) or ``"walk"`` (single support).
        stance: Stance leg (0 left, 1 right) in single support.
        step_time: Time since the start of the current step [s].
        step_count: Number of completed steps.
        swing_target: Current landing target of the swing foot, world x, y [m].
        last_step: Last realised step (x, y) in the heading frame [m].
        speed_gain: Adapted speed gain g per axis (sagittal, lateral), v_orbit = (1 + g) v_d.
    """

    mode: str = "shift"
    stance: int = RIGHT
    step_time: float = 0.0
    step_count: int = 0
    swing_target: np.ndarray | None = None
    last_step: np.ndarray | None = None
    speed_gain: np.ndarray | None = None


class WalkingController:
    """H-LIP walking with a projection-IK whole-body controller.

    Args:
        scene: The compiled scene.
        config: Controller parameters.
        goal: Goal x, y [m].
        heading: Desired heading [rad] (the start yaw: the robot walks in any direction
            without turning).
        probe: Optional probing behaviour (kick each box once before heading to the goal).
        box_observer: Perception of the boxes (pose, twist, size), needed with ``probe``.
        box_frictions: Box–floor μ per box, known to the controller (mass estimation).
        safety: Optional CBF safety planner between the goal reference and the stepping
            layer (the ``cbf`` methods); it needs ``box_observer``. With probing it takes
            over once every box is probed, using the estimator's priority order.
        dob: Run the disturbance observers of ``config.dob`` on the stepping law, one per
            plane (the ``cbf-dob`` method); none run when its kind is ``"off"``.
    """

    def __init__(self, scene: Scene, config: ControllerConfig, goal: np.ndarray,
                 heading: float = 0.0, probe: ProbePlanner | None = None,
                 box_observer: BoxSource | None = None,
                 box_frictions: Sequence[float] = (),
                 safety: SafetyPlanner | None = None, dob: bool = False) -> None:
        self.scene = scene
        self.model = scene.model
        self.index = scene.index
        self.config = config
        self.kin = CassieKinematics(self.model, self.index)
        self.goal = np.asarray(goal, float)
        self.heading = float(heading)
        self._heading_cos, self._heading_sin = math.cos(self.heading), math.sin(self.heading)
        # Desired orientations for the fixed heading: pelvis level, each foot flat and turned
        # with the heading from its home orientation.
        self._pelvis_quat_des = yaw_quat(self.heading)
        self._foot_quat_des = np.zeros((2, 4))
        for leg in range(2):
            mujoco.mju_mulQuat(self._foot_quat_des[leg], self._pelvis_quat_des,
                               self.kin.foot_home_quat[leg])
        hc = config.hlip
        self.hlip = HlipModel(hc.z0, hc.t_ssp, hc.t_dsp)
        self.gain = lqr_gain(self.hlip, q=hc.lqr_q, r=hc.lqr_r)
        self._stepping = StepPlanner(self.hlip, self.gain)
        # Disturbance observers on the stepping law, (sagittal, lateral), and the correction
        # they add to the current swing's step [m] (zero without them).
        self.observers: tuple[StepObserver, StepObserver] | None = None
        if dob and config.dob.kind != "off":
            self.observers = (_make_observer(config.dob, self.hlip, self.gain),
                              _make_observer(config.dob, self.hlip, self.gain))
        self.dob_correction = np.zeros(2)
        # The step of the last touchdown as the observers see it (``dob.step_input``), and the
        # law's latest step command (x, y), heading frame [m].
        self._dob_step = np.zeros(2)
        self._step_command = np.zeros(2)
        # Orbits are linear in (velocity, width): tabulate the unit responses once instead of
        # solving the 2x2 fixed-point systems every planner tick.
        self._p1_unit = p1_orbit(self.hlip, 1.0)[0]
        unit_v = p2_orbit(self.hlip, 1.0, 0.0)
        unit_w = p2_orbit(self.hlip, 0.0, 1.0)
        self._p2_velocity = (unit_v[0], unit_v[1])
        self._p2_width = (unit_w[0], unit_w[1])
        self.sim_dt = self.model.opt.timestep
        self.planner_every = round(config.rates.pd_hz / config.rates.planner_hz)
        if abs(1.0 / self.sim_dt - config.rates.pd_hz) > 1e-6 * config.rates.pd_hz:
            raise ValueError("controller.rates.pd_hz must equal 1 / simulation timestep")
        self.planner_dt = self.planner_every * self.sim_dt
        self._speed_gain_rates = np.array([hc.speed_gain_rate, hc.lateral_speed_gain_rate])
        g = config.gains
        leg_gains = {
            "stance": (np.array(g.stance_kp), np.array(g.stance_kd)),
            "swing": (np.array(g.swing_kp), np.array(g.swing_kd)),
            "double": (np.array(g.double_kp), np.array(g.double_kd)),
        }
        self._gains = leg_gains
        self._motor_dofs = self.index.motor_dofs.astype(np.int64)
        self._no_passive = np.zeros(self.model.nu, bool)
        # Passive stance toe per stance leg (DESIGN.md 4b item 4).
        self._passive_toe = np.zeros((2, self.model.nu), bool)
        self._passive_toe[0, 4] = self._passive_toe[1, 9] = True
        nu = self.model.nu
        self.kp = np.zeros(nu)
        self.kd = np.zeros(nu)
        self.q_des = np.zeros(nu)
        self.qdot_des = np.zeros(nu)
        self.tau_ff = np.zeros(nu)
        self.tau = np.zeros(nu)
        nv = self.model.nv
        self._task_single = np.zeros((11, nv))
        self._error_single = np.zeros(11)
        self._velocity_single = np.zeros(11)
        self._constraints_single = np.zeros((19, nv))
        self.saturated = False
        self._t_plan = 0.0
        self._tick = 0
        self.gait = GaitState()
        self.navigator: Navigator | None = None
        self._swing: SwingTrajectory | None = None
        self._step_start_com = np.zeros(2)
        self._step_start_time = 0.0
        self._prev_step_start_com: np.ndarray | None = None
        self._prev_step_start_time = 0.0
        self._swing_lifted = False
        self._shift_from = np.zeros(3)
        self._shift_to = np.zeros(3)
        self.desired_velocity = np.zeros(2)
        self.ik_rank = 0
        if (probe is not None or safety is not None) and box_observer is None:
            raise ValueError("probing and the safety planner need a box observer")
        self.safety = safety
        self.safety_step: PlannerStep | None = None
        self._safety_every = round(config.rates.planner_hz / config.safety.rate_hz)
        self._safety_ticks = 0
        self._safety_active = False
        self.probe = probe
        self.box_observer = box_observer
        est = config.estimation
        self.estimator = (OnlineEstimator(self.index.mass, self.hlip.lam, box_frictions,
                                          gamma=est.gamma, force_scale=est.force_scale)
                          if probe is not None else None)
        if probe is not None:
            probe.on_probed = self._finish_box
        self._mass_matrix = np.zeros((self.model.nv, self.model.nv))
        # Joint accelerations for the inverse-dynamics force estimate: filtered velocity
        # differences at the planner rate (cut-off in ACCELERATION_CUTOFF_HZ).
        self._qacc_filter = DerivativeFilter(self.index.robot_nv, ACCELERATION_CUTOFF_HZ)
        self._swing_error = 0.0
        self.probe_target: ProbeTarget | None = None
        self.probe_done_time: float | None = None
        self._kick_step: int | None = None  # step count of the swing that is the kick
        self._poke_reach = np.zeros(2)
        self._probe_steps_seen = 0

    # ------------------------------------------------------------------ public API
    def reset(self, data: mujoco.MjData) -> None:
        """Initialise the gait from the current (standing, double-support) state."""
        self._tick = 0
        self.gait = GaitState(speed_gain=np.zeros(2), last_step=np.zeros(2))
        if self.observers is not None:
            for observer in self.observers:
                observer.reset()
        self.dob_correction[:] = 0.0
        self._dob_step[:] = 0.0
        self._step_command[:] = 0.0
        self.kin.update(data)
        pelvis = data.qpos[0:2].copy()
        self.navigator = Navigator(pelvis, self.goal, self.config.navigation,
                                   start_time=data.time + SHIFT_DURATION)
        stance = self.gait.stance
        pivot = self.kin.ankle_pos[stance]
        self._shift_from = self.kin.com.copy()
        # Mid-stance of the first stance on the in-place P2 orbit (the function gives the left
        # stance's offset; the right stance's is its mirror). Sagittal offset zero.
        p_mid = mid_stance_offset(self.hlip, self.config.hlip.step_width)
        if stance == RIGHT:
            p_mid = -p_mid
        offset = self._to_world(np.array([0.0, float(p_mid)]))
        ground = FLOOR_HEIGHT
        self._shift_to = np.array([pivot[0] + offset[0], pivot[1] + offset[1],
                                   ground + self.config.hlip.z0])
        self._shift_start = data.time

    def step(self, data: mujoco.MjData) -> None:
        """One control tick: planner every ``planner_every`` ticks, PD every tick."""
        if self._tick % self.planner_every == 0:
            self._plan(data)
            self._t_plan = data.time
        self._tick += 1
        idx = self.index
        self.saturated = joint_pd_nb(
            self.kp, self.kd, self.q_des, self.qdot_des, data.time - self._t_plan,
            data.qpos[idx.motor_qpos], data.qvel[idx.motor_dofs], self.tau_ff, idx.gear,
            idx.ctrl_max, data.ctrl, self.tau)

    # ------------------------------------------------------------------ planner
    def _to_world(self, local_xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.array([c * local_xy[0] - s * local_xy[1], s * local_xy[0] + c * local_xy[1]])

    def _to_local(self, world_xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.array([c * world_xy[0] + s * world_xy[1], -s * world_xy[0] + c * world_xy[1]])

    def _touching(self, data: mujoco.MjData, leg: int) -> bool:
        return bool(data.sensordata[self.scene.touch_sensors[leg]] > TOUCH_THRESHOLD)

    def _plan(self, data: mujoco.MjData) -> None:
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            raise ControlFault("physics", f"non-finite robot state at t = {data.time:.4f} s")
        kin = self.kin
        kin.update(data)
        com_vel = kin.com_jac @ data.qvel
        if self.gait.mode == "shift":
            self._plan_shift(data, com_vel)
        else:
            self._plan_walk(data, com_vel)

    def _set_gains(self, roles: tuple[str, str]) -> None:
        for leg, role in enumerate(roles):
            kp, kd = self._gains[role]
            self.kp[5 * leg:5 * leg + 5] = kp
            self.kd[5 * leg:5 * leg + 5] = kd

    def _pelvis_rows(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Pelvis orientation rows and their damped error e + T_d (0 − ω) (world frame)."""
        err = quat_error(self._pelvis_quat_des, data.qpos[3:7])
        omega = self.kin.pelvis_jac_rot @ data.qvel
        return self.kin.pelvis_jac_rot, err - self.config.task.pelvis_damping_time * omega

    def _plan_shift(self, data: mujoco.MjData, com_vel: np.ndarray) -> None:
        """Double support: move the COM to the first stance foot's mid-stance point."""
        kin = self.kin
        s = min((data.time - self._shift_start) / SHIFT_DURATION, 1.0)
        blend = 3 * s * s - 2 * s * s * s
        blend_rate = (6 * s - 6 * s * s) / SHIFT_DURATION if s < 1.0 else 0.0
        com_des = self._shift_from + (self._shift_to - self._shift_from) * blend
        com_vel_des = (self._shift_to - self._shift_from) * blend_rate
        pelvis_jac, pelvis_err = self._pelvis_rows(data)
        task_jac = np.vstack((kin.com_jac, pelvis_jac))
        com_err = com_des - kin.com
        com_err[2] += self.config.task.com_height_damping_time * (com_vel_des[2] - com_vel[2])
        error = np.concatenate((com_err, pelvis_err))
        velocity = np.concatenate((com_vel_des, np.zeros(3)))
        constraints = np.vstack((kin.loop_jac, kin.spring_jac,
                                 kin.foot_contact_rows(LEFT, False),
                                 kin.foot_contact_rows(RIGHT, False)))
        # Feed-forward in double support: 3 force rows per foot (no ground moments).
        ff_constraints = np.vstack((kin.loop_jac, kin.spring_jac,
                                    kin.foot_jac_pos[LEFT], kin.foot_jac_pos[RIGHT]))
        self._solve(data, task_jac, error, velocity, constraints, ff_constraints, False,
                    self._no_passive, FF_RCOND_DOUBLE)
        self._set_gains(("double", "double"))
        if s >= 1.0:
            self._begin_walk(data, kin.com[:2].copy())

    def _begin_walk(self, data: mujoco.MjData, com_xy: np.ndarray) -> None:
        gait = self.gait
        gait.mode = "walk"
        # The shift ends at mid-stance of the orbit: the first step is a half step.
        gait.step_time = 0.5 * self.hlip.t_ssp
        self._start_swing(data, com_xy)

    def _finish_box(self, box: int) -> bool:
        """Estimate a probed box's mass now; whether it is known (the box slid)."""
        return self.estimator.finish_box(box).best.known

    def _estimate(self, data: mujoco.MjData, com_vel: np.ndarray, boxes: BoxView,
                  target: ProbeTarget) -> None:
        """Feed the online estimator (the probe planner closes each box's estimate)."""
        kin, swing = self.kin, 1 - self.gait.stance
        # The foot's front end (capsule half-length plus radius along the foot line).
        front = kin.rigid_foot_pos[swing][:2] + FOOT_FRONT_OFFSET * kin.foot_line[swing][:2]
        # Swing-foot Jacobian w.r.t. the swing motors, the knee column including the tarsus it
        # drives through the achilles rod (d tarsus / d knee from the rigid map).
        leg = self.index.legs[swing]
        jac = kin.foot_jac_pos[swing][:, leg.motor_dofs].copy()
        knee = data.qpos[leg.knee_qpos]
        slope = (kin.rigid_map(knee + 1e-4) - kin.rigid_map(knee - 1e-4)) / 2e-4
        jac[:, 3] += slope * kin.foot_jac_pos[swing][:, leg.tarsus_dof]
        pd_torque = (self.tau - self.tau_ff)[5 * swing:5 * swing + 5]
        # Inverse-dynamics residual on the robot's own dofs, from its own model and commands.
        n = self.index.robot_nv
        qacc = self._qacc_filter.update(data.time, data.qvel[:n])
        probing = target.phase in ("kick", "settle")
        foot_force = None
        if probing:
            mujoco.mj_fullM(self.model, data, self._mass_matrix)
            applied = data.qfrc_actuator[:n] + data.qfrc_passive[:n]
            constraints = np.vstack((kin.loop_jac[:, :n],
                                     kin.foot_contact_rows(self.gait.stance, True)[:, :n]))
            foot_force = contact_force_from_residual(
                self._mass_matrix[:n, :n], qacc, data.qfrc_bias[:n], applied, constraints,
                kin.foot_jac_pos[swing][:, :n])
        self.estimator.update(data.time, kin.com, com_vel, kin.ankle_pos[self.gait.stance][:2],
                              self._swing_error, front, boxes.positions, boxes.velocities,
                              boxes.half_sizes, jac, pd_torque,
                              target.box if probing else None, foot_force)

    def _navigate(self, data: mujoco.MjData, com_vel: np.ndarray) -> np.ndarray:
        """Desired velocity: toward the probing standoff while probing, else the goal.

        Toward the goal the velocity comes from the safety planner when there is one.
        """
        pelvis = data.qpos[0:2]
        if self.probe is None or self.probe.done:
            if self.safety is not None:
                return self._safe_velocity(data, pelvis)
            return self.navigator.desired_velocity(data.time, pelvis, self.heading)
        boxes = self._perceive(data)
        stepped = self.gait.step_count != self._probe_steps_seen
        self._probe_steps_seen = self.gait.step_count
        target = self.probe.update(pelvis, boxes.positions, boxes.half_depths, stepped)
        self.probe_target = target
        self._estimate(data, com_vel, boxes, target)
        if target.phase == "done":
            self.probe_done_time = data.time
            self.navigator.restart(data.time, pelvis)
            if self.safety is not None:
                return self._safe_velocity(data, pelvis)
            return self.navigator.desired_velocity(data.time, pelvis, self.heading)
        return self.navigator.velocity_toward(data.time, pelvis, self.heading, target.goal)

    def _safe_velocity(self, data: mujoco.MjData, pelvis: np.ndarray) -> np.ndarray:
        """Heading-frame velocity command from the CBF safety planner (at its own rate).

        The planner starts at the pelvis with the current command as its velocity; between
        its ticks the last command is held. The command passes through the navigator's speed
        and rate limits like any other.
        """
        safety = self.safety
        if not self._safety_active:
            self._safety_active = True
            self._safety_ticks = 0
            safety.reset(pelvis, self._to_world(self.desired_velocity))
        if self._safety_ticks % self._safety_every == 0:
            boxes = self._perceive(data)
            order = self.estimator.order if self.estimator is not None else range(
                len(boxes.positions))
            self.safety_step = safety.step(self.navigator.reference(data.time), pelvis,
                                           boxes.positions, boxes.velocities, order)
            _require_finite("safety", "planner command [m/s]", self.safety_step.command)
        self._safety_ticks += 1
        return self.navigator.limit(data.time, self.safety_step.command, self.heading)

    def _perceive(self, data: mujoco.MjData) -> BoxView:
        """The perceived boxes, checked finite (a NaN pose would poison every layer after)."""
        boxes = self.box_observer(data)
        _require_finite("perception", "box positions [m]", boxes.positions)
        _require_finite("perception", "box velocities [m/s]", boxes.velocities)
        return boxes

    def _start_swing(self, data: mujoco.MjData, com_xy: np.ndarray) -> None:
        swing = 1 - self.gait.stance
        target = self.probe_target
        kick = (target is not None and target.kick_leg == swing and self._kick_step is None
                and self.gait.mode == "walk" and self.gait.step_time == 0.0)
        if kick:
            self._kick_step = self.gait.step_count
            # Reach of the poke: from the lifting foot to the target past the near face, along
            # the heading (the lateral placement is left to the stepping law).
            forward = np.array([self._heading_cos, self._heading_sin])
            reach = float(forward @ (target.kick_target - self.kin.rigid_foot_pos[swing][:2]))
            probe_cfg = self.config.probe
            cap = probe_cfg.max_reach * (1.0 + probe_cfg.repoke_reach_gain
                                         * self.probe.poke_count(target.box))
            self._poke_reach = forward * min(max(reach, 0.0), cap)
        self._swing = SwingTrajectory(
            start=self.kin.rigid_foot_pos[swing].copy(),
            apex_height=(self.config.probe.kick_apex_height if kick
                         else self.config.swing.apex_height),
            strike_depth=self.config.swing.strike_depth,
            ground_z=FLOOR_HEIGHT + FOOT_RADIUS,
        )
        self._step_start_com = com_xy
        self._step_start_time = data.time
        self._swing_lifted = False

    def _switch_stance(self, data: mujoco.MjData, com_vel: np.ndarray) -> None:
        gait = self.gait
        kin = self.kin
        old_stance = gait.stance
        new_stance = 1 - old_stance
        if self.observers is not None:
            # Touchdown k: the pre-impact state x_k on the old stance follows the step u_{k−1}
            # of the previous touchdown. The correction for the coming step is recomputed every
            # tick by _step_lengths, so the one returned here is not kept.
            x_pre = self._preimpact_state(com_vel)
            for plane, observer in enumerate(self.observers):
                observer.correction(x_pre[2 * plane:2 * plane + 2], float(self._dob_step[plane]))
        step_world = kin.ankle_pos[new_stance][:2] - kin.ankle_pos[old_stance][:2]
        gait.last_step = self._to_local(step_world)
        if self.observers is not None:
            # u_k: the step realised now, or the last command of the swing that just ended.
            measured = self.config.dob.step_input == "measured"
            self._dob_step[:] = gait.last_step if measured else self._step_command
        # Per-step adaptation of a speed gain g on the orbit velocity, v_orbit = (1 + g) v_d
        # (DESIGN.md 4d): the H-LIP pivot is not where the model puts it, which biases the
        # realised speed like a wrong gain. A gain, unlike an additive integral, cannot keep the
        # robot creeping once the command is zero (it would walk into a box at a standoff).
        # It adapts only while the command is large enough to measure a ratio. The lateral COM
        # sways by about a step width every step, so its mean velocity is taken over two steps.
        duration = data.time - self._step_start_time
        if duration > 0.5 * self.hlip.t_ssp:
            com_xy = kin.com[:2].copy()
            realised = self._to_local(com_xy - self._step_start_com) / duration
            if self._prev_step_start_com is not None:
                two_step = data.time - self._prev_step_start_time
                realised[1] = self._to_local(com_xy - self._prev_step_start_com)[1] / two_step
            hc = self.config.hlip
            command = self.desired_velocity
            measurable = np.abs(command) >= hc.speed_gain_min_command
            if self._prev_step_start_com is None:
                measurable[1] = False
            ratio_error = np.where(measurable, (command - realised)
                                   / np.where(measurable, command, 1.0), 0.0)
            gait.speed_gain = np.clip(gait.speed_gain + self._speed_gain_rates * ratio_error,
                                      -hc.speed_gain_max, hc.speed_gain_max)
        self._prev_step_start_com = self._step_start_com
        self._prev_step_start_time = self._step_start_time
        if self._kick_step is not None and self._kick_step == gait.step_count:
            self.probe.kick_finished()
            self._kick_step = None
        gait.stance = new_stance
        gait.step_time = 0.0
        gait.step_count += 1
        self._start_swing(data, kin.com[:2].copy())

    def _plan_walk(self, data: mujoco.MjData, com_vel: np.ndarray) -> None:
        gait, kin, hc = self.gait, self.kin, self.config.hlip
        gait.step_time += self.planner_dt
        swing = 1 - gait.stance
        phase = gait.step_time / hc.t_ssp
        touching = self._touching(data, swing)
        self._swing_lifted |= not touching
        # The step ends at touchdown of the swing foot once past ``early_touchdown_phase`` (a
        # touch right after lift-off, or at the start of the first, half-length step, is the
        # foot still being down), or at ``late_touchdown_phase`` without one.
        swing_cfg = self.config.swing
        if phase >= swing_cfg.late_touchdown_phase or (
                self._swing_lifted and touching and phase > swing_cfg.early_touchdown_phase):
            self._switch_stance(data, com_vel)
            swing = 1 - gait.stance
            phase = gait.step_time / hc.t_ssp
        stance = gait.stance
        c, s = self._heading_cos, self._heading_sin
        pivot_x, pivot_y = kin.ankle_pos[stance, 0], kin.ankle_pos[stance, 1]
        x_pre = self._preimpact_state(com_vel)
        self.desired_velocity = self._navigate(data, com_vel)
        _require_finite("navigation", "desired velocity [m/s]", self.desired_velocity)
        vel_x = float(self.desired_velocity[0] * (1.0 + gait.speed_gain[0]))
        vel_y = float(self.desired_velocity[1] * (1.0 + gait.speed_gain[1]))
        step_x, step_y = self._step_lengths(x_pre, vel_x, vel_y, swing)
        _require_finite("gait", "step lengths [m]", (step_x, step_y))
        # Landing point of the ankle, tracked at the foot centre.
        off_x = step_x + kin.ankle_to_centre[swing, 0]
        off_y = step_y + kin.ankle_to_centre[swing, 1]
        target = np.array([pivot_x + c * off_x - s * off_y, pivot_y + s * off_x + c * off_y])
        gait.swing_target = target
        foot_des, foot_vel_des = self._swing.evaluate(target, phase, hc.t_ssp)
        if self._kick_step == gait.step_count:
            # A probing poke: out through the box's near face and back onto the swing path,
            # which still lands where the stepping law says.
            bump, bump_rate = poke_profile(phase, *POKE_WINDOW)
            foot_des[:2] += self._poke_reach * bump
            foot_vel_des[:2] += self._poke_reach * bump_rate / hc.t_ssp
        # Tasks, filled in place. Rows: pelvis x, y held where they are (0-1, zero error and
        # the measured velocity), COM height (2), pelvis orientation (3-5), swing-foot position
        # (6-8), swing-foot yaw and pitch (9-10).
        task_jac, error, velocity = self._task_single, self._error_single, self._velocity_single
        pelvis_jac, error[3:6] = self._pelvis_rows(data)
        error[0:2] = 0.0
        error[2] = (FLOOR_HEIGHT + hc.z0 - kin.com[2]
                    - self.config.task.com_height_damping_time * com_vel[2])
        error[6:9] = foot_des - kin.rigid_foot_pos[swing]
        self._swing_error = float(np.linalg.norm(error[6:9]))
        foot_axes = kin.foot_orientation_rows(swing)
        error[9:11] = foot_axes @ quat_error(self._foot_quat_des[swing],
                                             kin.rigid_foot_quat[swing])
        velocity[0:2] = kin.pelvis_jac_pos[:2] @ data.qvel
        velocity[2:6] = 0.0
        velocity[6:9] = foot_vel_des
        velocity[9:11] = 0.0
        task_jac[0:2] = kin.pelvis_jac_pos[:2]
        task_jac[2] = kin.com_jac[2]
        task_jac[3:6] = pelvis_jac
        task_jac[6:9] = kin.foot_jac_pos[swing]
        np.dot(foot_axes, kin.foot_jac_rot[swing], out=task_jac[9:11])
        constraints = self._constraints_single
        constraints[0:10] = kin.loop_jac
        constraints[10:14] = kin.spring_jac
        kin.foot_contact_rows(stance, False, out=constraints[14:19])
        # Feed-forward in single support: all six stance-foot rows, i.e. the IK rows plus the
        # roll about the foot line; the stance toe is passive.
        roll_row = (kin.foot_line[stance] @ kin.foot_jac_rot[stance])[None, :]
        self._solve(data, task_jac, error, velocity, constraints, roll_row, True,
                    self._passive_toe[stance], FF_RCOND_SINGLE)
        roles = ("stance", "swing") if stance == LEFT else ("swing", "stance")
        self._set_gains(roles)

    def _preimpact_state(self, com_vel: np.ndarray) -> tuple[float, float, float, float]:
        """H-LIP pre-impact state per plane on the current stance, heading frame.

        The COM relative to the stance ankle (with the stance toe passive the ground force
        passes through the ankle: that is the pivot), predicted in closed form to the nominal
        end of the step (the measured state once the step is past it). Scalar math: this runs
        at the planner rate.

        Args:
            com_vel: COM velocity, world (3,) [m/s].

        Returns:
            ``(p_x, v_x, p_y, v_y)`` [m, m/s, m, m/s].
        """
        kin, stance = self.kin, self.gait.stance
        c, s = self._heading_cos, self._heading_sin
        dx, dy = kin.com[0] - kin.ankle_pos[stance, 0], kin.com[1] - kin.ankle_pos[stance, 1]
        p_x, p_y = c * dx + s * dy, -s * dx + c * dy
        v_x, v_y = c * com_vel[0] + s * com_vel[1], -s * com_vel[0] + c * com_vel[1]
        lam = self.hlip.lam
        time_left = max(self.config.hlip.t_ssp - self.gait.step_time, 0.0)
        ch, sh = math.cosh(lam * time_left), math.sinh(lam * time_left)
        return (p_x * ch + v_x * sh / lam, p_x * lam * sh + v_x * ch,
                p_y * ch + v_y * sh / lam, p_y * lam * sh + v_y * ch)

    def _step_lengths(self, x_pre: tuple[float, float, float, float], vel_x: float,
                      vel_y: float, swing: int) -> tuple[float, float]:
        """Step of the current swing per plane: H-LIP law, observer correction, then clamps.

        The law is u = u^H + K (x̂⁻ − x^H) on the target orbit of each plane (P1 sagittal,
        P2 lateral). With observers, their correction for the predicted pre-impact state is
        added before the clamps, so the step-length limits hold whatever they estimate; it is
        previewed every tick and committed at touchdown (``_switch_stance``) with the state
        then measured.

        The lateral observer sees the raw heading-frame lateral state and step, signs
        alternating with the stance: the step-to-step relation x_{k+1} = A x_k + B u_k holds
        for any step sequence, so the P2 orbit leaves a zero residual and the estimate is the
        disturbance that is constant in the heading frame (a sideways push, a box pushed
        aside), which shifts both steps the same way. Mirroring one stance's state and step
        would break that relation (the mirrored sequence obeys −A, −B); a disturbance that
        alternates with the stance is near the step-rate Nyquist frequency, which the Q-filter
        attenuates.

        Args:
            x_pre: Predicted pre-impact state ``(p_x, v_x, p_y, v_y)`` [m, m/s, m, m/s].
            vel_x: Orbit velocity along the heading [m/s].
            vel_y: Orbit velocity across the heading [m/s].
            swing: Swing leg (0 left, 1 right).

        Returns:
            ``(step_x, step_y)`` from the stance ankle, heading frame [m].
        """
        hc = self.config.hlip
        # Target orbits (linear in velocity and width, tabulated in __init__). Left swing
        # (right stance) takes step u_a after the pre-impact state x_a, the right swing u_b.
        period, width = self.hlip.step_period, hc.step_width
        x_star = vel_x * self._p1_unit
        side = 0 if swing == LEFT else 1
        x_lat = vel_y * self._p2_velocity[side] + width * self._p2_width[side]
        u_lat = vel_y * period + (width if swing == LEFT else -width)
        step_x = self._stepping.step(x_pre[0:2], x_star, vel_x * period)
        step_y = self._stepping.step(x_pre[2:4], x_lat, u_lat)
        observers = self.observers
        if observers is not None:
            last, correction = self._dob_step, self.dob_correction
            correction[0] = observers[0].preview(x_pre[0:2], float(last[0]))
            correction[1] = observers[1].preview(x_pre[2:4], float(last[1]))
            step_x += float(correction[0])
            step_y += float(correction[1])
        step_x = min(max(step_x, -hc.step_x_max), hc.step_x_max)
        if swing == LEFT:
            step_y = min(max(step_y, hc.step_y_min), hc.step_y_max)
        else:
            step_y = min(max(step_y, -hc.step_y_max), -hc.step_y_min)
        if observers is not None:
            self._step_command[0], self._step_command[1] = step_x, step_y
        return step_x, step_y

    def _solve(self, data: mujoco.MjData, task_jac: np.ndarray, error: np.ndarray,
               velocity: np.ndarray, constraints: np.ndarray, ff_rows: np.ndarray,
               ff_extends_ik: bool, passive: np.ndarray, ff_rcond: float) -> None:
        """Projection IK and gravity feed-forward in one compiled call (``wbc.kernels``)."""
        dq, qdot, rank, _, tau_ff = wbc_solve_nb(
            constraints, task_jac, error, velocity, IK_RCOND, ff_rows, ff_extends_ik,
            self._motor_dofs, data.qfrc_bias, passive, ff_rcond)
        _require_finite("wbc", "IK step [rad]", dq)
        _require_finite("wbc", "IK joint velocity [rad/s]", qdot)
        _require_finite("wbc", "feed-forward torque [N·m]", tau_ff)
        motors = self.index.motor_dofs
        self.q_des = data.qpos[self.index.motor_qpos] + dq[motors]
        self.qdot_des = qdot[motors]
        self.tau_ff = tau_ff
        self.ik_rank = rank


def _make_observer(config: DobConfig, model: HlipModel, gain: np.ndarray) -> StepObserver:
    """The disturbance observer of one plane for a kind other than ``"off"``.

    Args:
        config: Observer parameters.
        model: Nominal H-LIP of the gait.
        gain: Stepping gain K [1, s].

    Returns:
        ``VelocityDob`` for ``"paper"``, ``StateDob`` for ``"state"``.
    """
    if config.kind == "paper":
        return VelocityDob(model, config.cutoff_hz, config.order)
    return StateDob(model, gain, config.cutoff_hz, config.order, config.hold)
