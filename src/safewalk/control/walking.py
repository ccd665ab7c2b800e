"""The walking controller: a composer that schedules its stages, nothing more.

One ``WalkingController`` drives a robot in a scene. Call order per control tick (the
controller sees the current kinematics with no second forward pass): ``mj_step1`` →
``controller.tick(data)`` (commands the servos) → ``mj_step2`` and ``control_every − 1`` more
simulation steps → ``controller.read_motors(data)``.

Rates: the joint PD runs every simulation step on the motors' measured state, tracking
q^d + q̇^d (t − t_tick) with the feed-forward torque, clipped at the motor limits, inside
MuJoCo's actuators (``safewalk.robots.servos``); the control tick runs every
``control_every`` simulation steps. A control tick, in order, each arrow a boundary where the
values handed on are checked finite (``safewalk.faults``):

    robot state (Biped.update)
      → gait clock: touchdown? (GaitScheduler) → stepping update (SteppingLaw.touchdown)
      → behaviour stage (BehaviourStage: a behaviour tick every ``behaviour_every`` ticks,
        its command held in between): box perception → probing / goal / safety planner
        → velocity command, heading to face (a swing that starts turns the heading frame
        towards it) → push pokes (after probing)                              [navigation]
      → interaction sensing (while probing: at behaviour ticks, and at every tick of a
        kick or settle, on that tick's perceived boxes)
      → box contact (optional, after probing): the plan's speed cap ahead of the feet (in
        the behaviour tick), the push in the H-LIP, the observers' gate (BoxContact,
        CorrectionGate)
      → stepping law: step of the current swing (SteppingLaw.plan)            [gait]
      → swing reference (GaitScheduler) → whole-body controller → joint targets  [wbc]
      → TickRecord

In the starting shift (double support) only the whole-body controller runs, on the gait's
COM reference; so while standing at rest, until the capture point leaves the feet's support
(a push: the robot steps) or the behaviour has somewhere to go again (``GaitScheduler``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from safewalk.behaviour.command import Behaviour
from safewalk.behaviour.detour import DetourReport
from safewalk.behaviour.heading import heading_between, turn_step
from safewalk.biped import LEFT, RIGHT, Biped
from safewalk.control.behaviour_stage import BehaviourStage
from safewalk.control.contact import BoxContact
from safewalk.control.record import Composition, GaitSnapshot, TickRecord
from safewalk.estimation.interaction import InteractionReport, InteractionSensing
from safewalk.faults import ControlFault, all_finite, require_finite
from safewalk.gait.scheduler import (
    STAND_DCM_GAIN,
    STAND_ENTRY_MARGIN,
    STAND_ENTRY_SPEED,
    STAND_STAGGER_MAX,
    STEP_OUT_SPEED,
    GaitScheduler,
    capture_point,
    left_share,
    support_excess,
)
from safewalk.gait.stepping import SteppingLaw, StepPlan
from safewalk.geometry import HeadingFrame
from safewalk.percepts import BoxView
from safewalk.robots.servos import PdServos
from safewalk.wbc.whole_body import JointTargets, WholeBodyController

RECOVERY_STEPS = 4
"""Steps a pushed robot takes before it may stand again."""
STAND_SLACK = 2.0
"""A standing robot walks again once the pelvis is this many goal tolerances from the goal."""


class WalkingController:
    """Schedules the stages of a control tick and commands the joint PD servos.

    Args:
        robot: The robot.
        servos: Its motors as joint PD servos.
        frame: The heading frame.
        gait: Shift, step timing, touchdown and swing path.
        stepping: The H-LIP stepping law.
        wbc: The whole-body controller.
        behaviour: Probing, navigation and the safety planner.
        interaction: The estimator's input stage, with probing (else None).
        perception: The boxes as perceived, when a stage needs them (else None).
        box_contact: The contact-aware stepping stage near the boxes, after probing (else None;
            needs ``perception``).
        composition: Which stages these are (for the record's readers).
        control_every: Simulation steps per control tick.
        sim_dt: Simulation step [s].
        stand: Stand in double support at rest (``Behaviour.at_rest``) instead of stepping in
            place.
        turn_step_max: Largest turn of the heading per step towards the command's heading
            [rad] (``safewalk.behaviour.heading``).
        behaviour_every: Control ticks per behaviour tick (``BehaviourStage``): the walking
            ticks in between hold its command. After standing, the first walking tick is one.

    Attributes:
        heading: The pelvis yaw the whole-body controller tracks now [rad]: the heading
            frame's, or during a turning swing on its way there from the last step's.
        tau: Joint torques of the last completed simulation step (nu,) [N·m].
        saturated: Whether a motor was at its limit in that step.
        record: The last control tick's record (None before the first).
        behaviour_stage: Schedules the behaviour, interaction sensing and push pokes; its
            ``command`` is the one the walking ticks follow.
    """

    def __init__(self, robot: Biped, servos: PdServos, frame: HeadingFrame, gait: GaitScheduler,
                 stepping: SteppingLaw, wbc: WholeBodyController, behaviour: Behaviour,
                 interaction: InteractionSensing | None,
                 perception: Callable[[mujoco.MjData], BoxView] | None,
                 composition: Composition, control_every: int, sim_dt: float,
                 box_contact: BoxContact | None = None, stand: bool = False,
                 turn_step_max: float = 0.0, behaviour_every: int = 1) -> None:
        self.robot = robot
        self.servos = servos
        self.frame = frame
        self.gait = gait
        self.stepping = stepping
        self.wbc = wbc
        self.behaviour = behaviour
        self.interaction = interaction
        self.perception = perception
        self.composition = composition
        self.control_every = control_every
        self.control_dt = control_every * sim_dt
        if box_contact is not None and perception is None:
            raise ValueError("the box-contact stage needs the boxes' perception")
        self.box_contact = box_contact
        self.stand = stand
        self.turn_step_max = turn_step_max
        self.heading = frame.yaw
        self._turn_from = frame.yaw  # the heading a turning swing started from [rad]
        self._turn_start = 0.0  # the step time at which it started [s]
        self._stand_after_step = 0  # the step count from which the robot may stand again
        self.record: TickRecord | None = None
        self._targets: JointTargets | None = None
        self._data: mujoco.MjData | None = None
        self._ticks = 0  # control ticks so far
        self.behaviour_stage = BehaviourStage(robot, behaviour, interaction, box_contact,
                                              self._perceive, behaviour_every)

    @property
    def tau(self) -> np.ndarray:
        """Joint torques of the last completed simulation step (nu,) [N·m]."""
        return self.servos.tau

    @property
    def saturated(self) -> bool:
        """Whether a motor was at its limit in the last completed simulation step."""
        return self.servos.saturated

    def reset(self, data: mujoco.MjData) -> None:
        """Start from the current (standing, double-support) state."""
        robot = self.robot
        robot.update(data)
        self.stepping.reset()
        self.gait.reset(robot.time, self.frame, robot.com, robot.pivot)
        self.behaviour.reset(self.gait.walk_start_time, robot.pelvis_xy)
        self.behaviour_stage.reset()
        self._ticks = 0

    def read_motors(self, data: mujoco.MjData) -> None:
        """Take in the torques the servos applied in the last completed simulation step."""
        self.servos.read(data)

    def _command_servos(self, data: mujoco.MjData) -> None:
        """Hand the tick's joint targets to the PD servos, for the steps until the next tick."""
        targets = self._targets
        assert targets is not None  # set by the tick's stage
        self.servos.command(data, targets.kp, targets.kd, targets.q_des, targets.qdot_des,
                            targets.tau_ff)

    def report(self) -> InteractionReport | None:
        """What the interaction stage learnt (None without probing); call after the episode."""
        return self.interaction.report() if self.interaction is not None else None

    def detour_report(self) -> DetourReport | None:
        """What the detour stage did (None without one); call after the episode."""
        detour = self.behaviour.detour
        return detour.report() if detour is not None else None

    def _perceive(self) -> BoxView:
        """The perceived boxes now, checked finite (a NaN pose would poison every stage)."""
        assert self.perception is not None  # a stage that perceives has a perception
        boxes = self.perception(self._data)
        require_finite("perception", "box positions [m]", boxes.positions)
        require_finite("perception", "box velocities [m/s]", boxes.velocities)
        return boxes

    def tick(self, data: mujoco.MjData) -> None:
        """One control tick (the stages in order, module docstring); sets ``record``."""
        if not (all_finite(data.qpos) and all_finite(data.qvel)):
            raise ControlFault("physics", f"non-finite robot state at t = {data.time:.4f} s")
        self._data = data
        self._ticks += 1
        self.robot.update(data)
        step = None
        mode = self.gait.state.mode
        if mode == "shift":
            self._shift_tick()
        elif mode == "walk" or self._stand_tick():
            step = self._walk_tick()
        state = self.gait.state
        interaction = self.interaction
        assert state.last_step is not None and self._targets is not None  # reset, then a stage
        self.record = TickRecord(
            self.robot.time, self.heading,
            GaitSnapshot(state.mode, state.stance, state.step_count, state.last_step,
                         state.last_pivot, state.swing_target),
            self.robot.com.copy(), self.behaviour_stage.command, step, self._targets,
            interaction.snapshot() if interaction is not None else None,
            self.stepping.dob_estimate, self.behaviour.probing, self.behaviour.probe_done_time)
        self._command_servos(data)

    def _set_targets(self, targets: JointTargets) -> None:
        require_finite("wbc", "IK joint targets [rad]", targets.q_des)
        require_finite("wbc", "IK joint velocity [rad/s]", targets.qdot_des)
        require_finite("wbc", "feed-forward torque [N·m]", targets.tau_ff)
        self._targets = targets

    def _shift_tick(self) -> None:
        """Double support: the COM moves onto the first stance foot's mid-stance point."""
        reference = self.gait.shift_reference(self.robot.time)
        self._set_targets(self.wbc.double_support(reference.com, reference.com_velocity))
        if reference.done:
            self.gait.begin_walk()
            self._start_swing()

    def _capture_point(self) -> np.ndarray:
        """The robot's capture point ξ, world x, y [m]."""
        return capture_point(self.robot.com, self.robot.com_velocity, self.stepping.model.lam)

    def _stand_tick(self) -> bool:
        """Standing: hold the COM over the feet; whether the robot must step this tick.

        The centre of pressure follows the capture-point law (``left_share``) through the
        feet's loads. A push makes the robot step: the capture point outside the feet's
        support (no centre of pressure can stop the COM then), or, once settled, the COM moving
        faster than ``STEP_OUT_SPEED``; the foot on the side the capture point went stays the
        stance and the other leg steps (``GaitScheduler.step_out``); so it does when the goal
        is no longer reached (such steps carried the robot away) or a route is found again.
        """
        robot, gait, frame = self.robot, self.gait, self.frame
        self._track_heading(done=True)
        capture = self._capture_point()
        reference = gait.stand_reference(robot.time)
        pushed = support_excess(frame, capture, robot.pivot, robot.foot_half_length) > 0.0 or (
            reference.done and np.hypot(*robot.com_velocity[:2]) > STEP_OUT_SPEED)
        if pushed or not self.behaviour.at_rest(robot.time, robot.pelvis_xy, slack=STAND_SLACK):
            middle = 0.5 * (robot.pivot[LEFT][:2] + robot.pivot[RIGHT][:2])
            lateral = frame.local(*(capture - middle))[1]
            # The stance on the side the capture point went: the COM moves toward it, as on
            # the gait's orbit. Little sideways motion: a half step, as after the shift.
            gait.step_out(RIGHT if lateral >= 0.0 else LEFT,
                          half=abs(frame.local(*robot.com_velocity[:2])[1]) < STEP_OUT_SPEED)
            self._stand_after_step = gait.state.step_count + RECOVERY_STEPS
            self._start_swing()
            return True
        target = capture_point(reference.com, reference.com_velocity, self.stepping.model.lam)
        share = left_share(capture, target, robot.pivot, STAND_DCM_GAIN)
        self._set_targets(self.wbc.double_support(reference.com, reference.com_velocity, share))
        return False

    def _start_swing(self) -> None:
        robot, gait = self.robot, self.gait
        heading = self.behaviour_stage.command.heading
        self._turn(self.frame.yaw if heading is None
                   else turn_step(self.frame.yaw, heading, self.turn_step_max))
        gait.start_swing(self.frame, robot.swing_point[gait.state.swing],
                         self.behaviour_stage.command.kick)
        self.stepping.start_step(robot.time, robot.com[:2].copy())
        if self.box_contact is not None:
            self.box_contact.swing_started(gait.kicking, gait.state.step_count)

    def _turn(self, yaw: float) -> None:
        """The swing that starts now walks in the heading frame of ``yaw`` [rad].

        The stepping law, the swing path and the behaviour's command take the new frame at
        once; the pelvis and the swing foot turn to it during the swing (``_track_heading``),
        from where the last swing's turn had come to (a swing may land before its time).
        """
        if yaw == self.frame.yaw and self.heading == yaw:
            return
        self._turn_from = self.heading
        self._turn_start = self.gait.state.step_time
        if yaw != self.frame.yaw:
            self.frame = HeadingFrame.from_yaw(yaw)
            self.behaviour.frame = self.frame

    def _track_heading(self, done: bool = False) -> None:
        """The pelvis yaw to track this tick, on the way from the swing's start heading.

        The share of the turn made is the share of the swing's time elapsed; ``done`` (in
        double support): the whole turn.
        """
        if self.heading == self.frame.yaw:
            return
        t_ssp = self.stepping.model.t_ssp
        share = 1.0 if done else ((self.gait.state.step_time - self._turn_start)
                                  / max(t_ssp - self._turn_start, 1e-9))
        self.heading = (self.frame.yaw if share >= 1.0
                        else heading_between(self._turn_from, self.frame.yaw, share))
        self.wbc.set_heading(self.heading)

    def _touchdown(self) -> None:
        """The swing foot landed: stepping update, stance switch, next swing."""
        robot, gait, stepping = self.robot, self.gait, self.stepping
        old = gait.state.stance
        new = 1 - old
        x_pre = (stepping.preimpact(self.frame, robot.com, robot.com_velocity, robot.pivot[old],
                                    gait.state.step_time)
                 if stepping.observers is not None else None)
        realised = self.frame.to_local(robot.pivot[new][:2] - robot.pivot[old][:2])
        stepping.touchdown(robot.time, self.frame, x_pre, realised, robot.com[:2].copy(),
                           self.behaviour_stage.command.velocity)
        if gait.switch_stance(realised, robot.pivot[new]):
            self.behaviour.kick_finished()
        if (self.stand and self.behaviour.at_rest(robot.time, robot.pelvis_xy)
                and gait.state.step_count >= self._stand_after_step
                and abs(realised[0]) <= STAND_STAGGER_MAX
                and np.hypot(*robot.com_velocity[:2]) <= STAND_ENTRY_SPEED
                and support_excess(self.frame, self._capture_point(), robot.pivot,
                                   robot.foot_half_length) <= -STAND_ENTRY_MARGIN):
            gait.begin_stand(robot.time, robot.com, robot.com_velocity, robot.pivot)
            return
        self._start_swing()

    def _walk_tick(self) -> StepPlan | None:
        """Single support: the stepping law places the swing foot, the WBC tracks it.

        None if the gait stopped at this tick's touchdown (then it stands).
        """
        robot, gait, stepping = self.robot, self.gait, self.stepping
        state = gait.state
        if gait.advance(self.control_dt, robot.touching(state.swing)):
            self._touchdown()
            if state.mode == "stand":
                self._stand_tick()  # just stopped, the capture point inside the support
                return None
        frame = self.frame  # after the touchdown: a new swing may have turned it
        stance, swing = state.stance, state.swing
        pivot = robot.pivot[stance]
        box_contact = self.behaviour_stage.contact_stage
        command = self.behaviour_stage.update(self._ticks, state, self._targets, self.tau)
        accel = (0.0, 0.0)
        if box_contact is not None:
            accel = box_contact.push_acceleration(robot.swing_point[swing])
        x_pre = stepping.preimpact(frame, robot.com, robot.com_velocity, pivot, state.step_time,
                                   accel)
        gate = stepping.gate
        if gate is not None:
            # Closed while probing (no box-contact stage yet): the probe measures its own push.
            gate.update(robot.time, box_contact.distance(robot.pelvis_xy)
                        if box_contact is not None else math.inf)
        step = stepping.plan(x_pre, command.velocity, swing)
        require_finite("gait", "step lengths [m]", (step.x, step.y))
        if box_contact is not None and box_contact.config.clip_landing:
            step = box_contact.clear_landing(step, pivot, robot.pivot_to_point[swing],
                                             gait.swing_start)
        reference = gait.swing_reference(frame, pivot, (step.x, step.y),
                                         robot.pivot_to_point[swing])
        self._track_heading()
        self._set_targets(self.wbc.single_support(stance, reference))
        return step
