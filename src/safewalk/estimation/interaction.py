"""Interaction sensing: the estimator's inputs from the robot's own model and signals.

While the robot probes the boxes, each control tick this stage forms what the online estimator
(``safewalk.estimation.online``) needs from the robot: its COM state and stance pivot, the
swing foot's front end, tracking error, motor Jacobian and joint PD torque, and, while a box is
kicked or settles, the inverse-dynamics force on the swing foot from the residual of the
robot's equations of motion (M q̈ + c − τ_motor − τ_passive, q̈ from filtered joint velocities,
projected on the null space of the loop closures and the stance foot). No contact force is read:
everything comes from the robot's model and its commands (the `Biped`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.biped import Biped
from safewalk.estimation.online import (
    BoxEstimates,
    DerivativeFilter,
    OnlineEstimator,
    RobotSignals,
    contact_force_from_residual,
)
from safewalk.estimation.samples import ContactWindow
from safewalk.geometry import GRAVITY
from safewalk.percepts import BoxView

ACCELERATION_CUTOFF_HZ = 40.0
"""Low-pass cut-off of the joint accelerations of the inverse-dynamics force estimate [Hz]."""


class PushDecision(NamedTuple):
    """Whether a box may be pushed, from its estimated slide force and the push capability.

    Attributes:
        slide_force_n: μ m̂ g, declared μ and estimated mass [N]; None while the mass is
            unknown.
        slide_force_std_n: μ σ_m g, the standard uncertainty of that force [N]; None if the
            estimate has none.
        capability_n: The largest slide force the robot pushes [N].
        push: Whether the box is pushed; a box that may be beyond the capability (F + z σ_F
            above it), or of unknown mass, is held by a hard barrier instead.
    """

    slide_force_n: float | None
    slide_force_std_n: float | None
    capability_n: float
    push: bool


def slide_force(friction: float, estimates: BoxEstimates | None
                ) -> tuple[float | None, float | None]:
    """The force that slides a box, F = μ m̂ g, and its uncertainty μ σ_m g [N].

    Args:
        friction: The box's declared Coulomb coefficient μ [-].
        estimates: Its mass estimates, or None if it was not probed.

    Returns:
        (F, σ_F); F None while the mass is unknown, σ_F None when the estimate has none.
    """
    best = estimates.best if estimates is not None else None
    if best is None or best.mass_kg is None:
        return None, None
    std = friction * best.std_kg * GRAVITY if best.std_kg is not None else None
    return friction * best.mass_kg * GRAVITY, std


def push_decision(friction: float, estimates: BoxEstimates | None, capability_n: float,
                  sigmas: float = 0.0) -> PushDecision:
    """Decide whether a box is pushed: F̂ + z σ_F ≤ capability, F̂ = μ m̂ g.

    Args:
        friction: The box's declared Coulomb coefficient μ [-].
        estimates: Its mass estimates, or None if it was not probed.
        capability_n: The push capability [N].
        sigmas: z ≥ 0; with z > 0 an estimate without an uncertainty is not pushed.

    Returns:
        The decision: not to push a box of unknown mass, or one whose force may exceed the
        capability.
    """
    force, std = slide_force(friction, estimates)
    if force is None or (sigmas > 0.0 and std is None):
        return PushDecision(force, std, capability_n, False)
    bound = force + sigmas * (std or 0.0)
    return PushDecision(force, std, capability_n, bound <= capability_n)


class InteractionSnapshot(NamedTuple):
    """The force estimates of the latest update, for metrics and logs.

    Attributes:
        force_cm: Centroidal estimate f_cm of the force on the box (3,) [N].
        force_imp: Impedance estimate f_imp (3,) [N].
        force_paper: The paper's blend γ f_cm + (1 − γ) f_imp (3,) [N].
        force_id: Inverse-dynamics estimate (3,) [N].
        in_contact: Whether the swing foot is in contact with each box (n,).
        order: Box indices by priority, highest first (heavier first, unknown first of all).
    """

    force_cm: NDArray[np.float64]
    force_imp: NDArray[np.float64]
    force_paper: NDArray[np.float64]
    force_id: NDArray[np.float64]
    in_contact: NDArray[np.bool_]
    order: tuple[int, ...]


class InteractionReport(NamedTuple):
    """What the estimation learnt over an episode.

    Attributes:
        estimates: Mass estimates of each probed box, by box index.
        windows: The contact samples recorded for each box (None for a box with none).
        order: Box indices by priority, highest first.
        dropped_samples: Ticks whose force estimate was not finite and was not recorded.
    """

    estimates: dict[int, BoxEstimates]
    windows: dict[int, ContactWindow | None]
    order: tuple[int, ...]
    dropped_samples: int


class InteractionSensing:
    """Prepares the online estimator's inputs from the robot each tick; owns the estimator.

    Args:
        robot: The robot.
        estimator: The online force and mass estimator.
        acceleration_cutoff_hz: Cut-off of the joint-acceleration filter [Hz].
    """

    def __init__(self, robot: Biped, estimator: OnlineEstimator,
                 acceleration_cutoff_hz: float = ACCELERATION_CUTOFF_HZ) -> None:
        self.robot = robot
        self.estimator = estimator
        self._qacc = DerivativeFilter(robot.robot_nv, acceleration_cutoff_hz)
        # Buffers of the inverse-dynamics estimate, refilled by each measuring tick: the stance
        # foot's six rows (all dofs), and the loop and stance rows on the robot's dofs.
        self._stance_rows = np.zeros((6, robot.nv))
        self._constraints = np.zeros((robot.holonomic_rows.shape[0] + 6, robot.robot_nv))

    @property
    def order(self) -> tuple[int, ...]:
        """Box indices by priority, highest first."""
        return self.estimator.order

    def slide_force(self, box: int) -> float | None:
        """μ m̂ g of a probed box [N] (`slide_force`); None while its mass is unknown."""
        return slide_force(self.estimator.frictions[box], self.estimator.estimates.get(box))[0]

    def push_decision(self, box: int, capability_n: float, sigmas: float = 0.0
                      ) -> PushDecision:
        """Whether ``box`` may be pushed now (`push_decision`, from the current estimate)."""
        return push_decision(self.estimator.frictions[box], self.estimator.estimates.get(box),
                             capability_n, sigmas)

    def update(self, stance: int, boxes: BoxView, measured_box: int | None,
               pd_torque: NDArray[np.float64], swing_error: float) -> None:
        """One probing tick.

        Args:
            stance: The stance leg.
            boxes: The boxes the probe perceived this tick.
            measured_box: The box being kicked or settling, whose contact is a measurement
                (None: no measurement this tick).
            pd_torque: The swing leg's joint PD torque, feed-forward excluded [N·m].
            swing_error: The swing foot's tracking error of the last tick [m].
        """
        robot, swing = self.robot, 1 - stance
        n = robot.robot_nv
        self._qacc.update(robot.time, robot.qvel[:n])
        foot_force = None
        if measured_box is not None:
            qacc = self._qacc.derivative
            constraints, n_loop = self._constraints, robot.holonomic_rows.shape[0]
            constraints[:n_loop] = robot.holonomic_rows[:, :n]
            constraints[n_loop:] = robot.contact_rows(stance, full=True,
                                                      out=self._stance_rows)[:, :n]
            foot_force = contact_force_from_residual(
                robot.mass_matrix(), qacc, robot.bias[:n], robot.applied_forces(), constraints,
                robot.foot_jac_pos[swing][:, :n])
        signals = RobotSignals(robot.time, robot.com, robot.com_velocity, robot.pivot[stance][:2],
                               swing_error, robot.foot_front(swing),
                               robot.swing_motor_jacobian(swing), pd_torque, foot_force)
        self.estimator.update(signals, boxes.positions, boxes.velocities, boxes.half_sizes,
                              measured_box)

    def finish_box(self, box: int) -> bool:
        """Estimate a probed box's mass now; whether it is known (the box slid)."""
        return self.estimator.finish_box(box).best.known

    def snapshot(self) -> InteractionSnapshot:
        """The latest estimates (the contact flags copied)."""
        est = self.estimator
        return InteractionSnapshot(est.force_cm, est.force_imp, est.force_paper, est.force_id,
                                   est.in_contact.copy(), est.order)

    def report(self) -> InteractionReport:
        """Everything learnt so far (call at the end of an episode: it copies the windows)."""
        est = self.estimator
        recorder = est.recorder
        windows = {box: recorder.window(box) if recorder.n_samples(box) else None
                   for box in range(len(est.frictions))}
        return InteractionReport(dict(est.estimates), windows, est.order, est.dropped_samples)
