"""The behaviour side of a walking tick, at the behaviour's own rate.

Every ``every``-th control tick (``controller.rates.behaviour_hz``) is a behaviour tick: the
boxes are perceived, the behaviour (probing, goal navigation, the safety planner:
``safewalk.behaviour.command``) gives the velocity command and the box-contact stage may add a
push poke to it; the control ticks in between hold that command. While probing, interaction
sensing runs at each behaviour tick and at every control tick of a kick or a settle, when the
estimator's force and velocity samples are the measurement the masses come from: at the
behaviour's rate a kick would give half as many (``docs/design.md`` §5.9).

MuJoCo-free: the boxes come from a ``perceive`` callable.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from safewalk.behaviour.command import REST, Behaviour, VelocityCommand
from safewalk.biped import Biped
from safewalk.control.contact import BoxContact
from safewalk.estimation.interaction import InteractionSensing
from safewalk.faults import require_finite
from safewalk.gait.scheduler import GaitState
from safewalk.percepts import BoxView
from safewalk.wbc.whole_body import JointTargets


class BehaviourStage:
    """Schedules the behaviour, interaction sensing and push pokes (module docstring).

    Args:
        robot: The robot's state (time, pelvis, COM, the motors of each leg).
        behaviour: Probing, navigation and the safety planner.
        interaction: The estimator's input stage, with probing (else None).
        box_contact: The contact-aware stepping stage, on after probing (else None).
        perceive: Perceives the boxes now, checked finite (each call one observation).
        every: Control ticks per behaviour tick, ≥ 1.

    Attributes:
        command: The latest behaviour tick's command (``REST`` before the first).
    """

    def __init__(self, robot: Biped, behaviour: Behaviour,
                 interaction: InteractionSensing | None, box_contact: BoxContact | None,
                 perceive: Callable[[], BoxView], every: int) -> None:
        if every < 1:
            raise ValueError(f"every must be at least 1, got {every!r}")
        self.robot = robot
        self.behaviour = behaviour
        self.interaction = interaction
        self.box_contact = box_contact
        self.perceive = perceive
        self.every = every
        self.command: VelocityCommand = REST
        self._due = 0  # the control tick from which the next behaviour tick is due

    @property
    def contact_stage(self) -> BoxContact | None:
        """The box-contact stage if it is on now: after probing (else None)."""
        return None if self.behaviour.probing else self.box_contact

    def reset(self) -> None:
        """Before an episode: no command yet, the first walking tick a behaviour tick."""
        self.command = REST
        self._due = 0

    def update(self, tick: int, state: GaitState, targets: JointTargets | None,
               tau: np.ndarray) -> VelocityCommand:
        """A walking tick's command: a new one at a behaviour tick, else the one held.

        Args:
            tick: The control tick's index, counting every tick (standing ones too), so that
                the first walking tick after a stand is a behaviour tick.
            state: The gait state after this tick's touchdown, if any.
            targets: The last tick's joint targets (their feed-forward and swing error).
            tau: The joint torques of the last simulation step (nu,) [N·m].

        Raises:
            ControlFault: A non-finite command (layer ``navigation``) or percept.
        """
        probing = self.behaviour.probing
        held = self.command.probe
        measuring = held is not None and held.measured_box is not None
        due = tick >= self._due
        boxes = (self.perceive() if probing and self.interaction is not None
                 and (due or measuring) else None)
        if due:
            self._due = tick + self.every
            self.command = self._behave(state, self.contact_stage, boxes)
        if boxes is not None:
            self._sense(state, boxes, targets, tau)
        return self.command

    def _behave(self, state: GaitState, box_contact: BoxContact | None,
                boxes: BoxView | None) -> VelocityCommand:
        """A behaviour tick: perceive, command, push poke.

        Args:
            state: The gait state.
            box_contact: The box-contact stage, if on now (after probing).
            boxes: This tick's perceived boxes, if already perceived (while probing); else the
                stages perceive them here.
        """
        robot = self.robot
        perceive = self.perceive if boxes is None else lambda: boxes
        if box_contact is not None:
            box_contact.perceive(perceive())
        forward_cap = (box_contact.forward_cap if box_contact is not None
                       and box_contact.config.slow_horizon > 0.0 else None)
        command = self.behaviour.command(robot.time, robot.pelvis_xy, state.step_count,
                                         perceive, forward_cap)
        require_finite("navigation", "desired velocity [m/s]", command.velocity)
        if box_contact is not None and box_contact.config.push_pokes:
            command = box_contact.poke(command, robot.com, state.step_count)
        return command

    def _sense(self, state: GaitState, boxes: BoxView, targets: JointTargets | None,
               tau: np.ndarray) -> None:
        """Interaction sensing of a probing tick: the boxes and the swing leg's PD torque."""
        probe = self.command.probe
        if probe is None:
            return
        # update() senses only with an interaction stage, and after the shift's targets.
        assert self.interaction is not None and targets is not None
        pd_torque = (tau - targets.tau_ff)[self.robot.leg_motors(state.swing)]
        self.interaction.update(state.stance, boxes, probe.measured_box, pd_torque,
                                targets.swing_error)
