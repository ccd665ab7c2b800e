"""Online interaction-force and mass estimation from the controller's own signals.

Per control tick the controller hands over its COM state, the stance pivot, the swing foot's
tracking error and the perceived boxes (pose and twist, never mass or contact forces). This
module forms the centroidal force estimate, detects foot–box contact, records contact windows
per box and, when a box's probe is over, estimates its mass with every estimator of
``safewalk.estimation.mass.ESTIMATORS`` (the paper's and better ones), then the priority order.
Pure numpy.

Centroidal estimate (the paper's f_cm): with the H-LIP's nominal ground force
f_ground = (m λ² (c − p)_xy, m g) — the pendulum force through the pivot p that holds the COM
c at constant height — Newton's law m c̈ = f_ground + f_ext − m g e_z gives the force of the
environment on the robot f_ext = m c̈ − f_ground + m g e_z, and the force on the box is −f_ext.
Inverse-dynamics estimate (better than both, the one the masses use by default): the residual of
the robot's equations of motion r = M q̈ + c − τ_motor − τ_passive (robot dofs, q̈ from filtered
joint velocities, all model quantities the controller owns; no contact force is read) is what
the constraint and contact forces must supply. Projected on the null space Z of the loop-closure
and stance-foot rows, the unknown constraint forces drop out and Zᵀ r = Zᵀ J_footᵀ f leaves the
force f the swing foot receives, solved by least squares (`contact_force_from_residual`).

Impedance estimate (the paper's f_imp). The paper writes it in task space, f_imp = K_p e +
K_d ė + Λ ë on the swing foot's tracking error e. This controller has no task-space impedance
to read those gains from: the swing foot follows the IK's joint targets through joint PD gains,
so the force the leg spends against a box shows up as joint PD torque, and the estimate is
formed there. The swing leg's joint PD torque τ_PD (feed-forward excluded) is what the leg
spends beyond its free motion; mapped to the foot with the leg's foot Jacobian J (3 × 5, the
knee column including the tarsus it drives), the foot pushes on its surroundings with
f_imp = (J Jᵀ)⁻¹ J τ_PD (the minimum-norm force that balances τ_PD). Blend:
f̂ = γ f_cm + (1 − γ) f_imp.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from safewalk.estimation.force import (
    ContactDetector,
    WindowRecorder,
    blend,
    centroidal_interaction_force,
)
from safewalk.estimation.mass import (
    BEST_ESTIMATOR,
    ESTIMATORS,
    MassEstimate,
    estimate_from_samples,
)
from safewalk.estimation.priority import PriorityOrder
from safewalk.geometry import GRAVITY


def contact_force_from_residual(mass_matrix: np.ndarray, qacc: np.ndarray, bias: np.ndarray,
                                applied: np.ndarray, constraint_jac: np.ndarray,
                                foot_jac: np.ndarray) -> np.ndarray:
    """Force the environment exerts on the swing foot, from the equations of motion.

    M q̈ + c = τ_applied + J_hᵀ λ + J_footᵀ f with unknown constraint forces λ (loops, stance
    foot). With Z an orthonormal basis of null(J_h): Zᵀ (M q̈ + c − τ_applied) = (J_foot Z)ᵀ f,
    solved for f in the least-squares sense.

    Args:
        mass_matrix: Joint-space inertia M of the robot (n, n).
        qacc: Joint accelerations q̈ (n,).
        bias: Coriolis, centrifugal and gravity forces c (n,).
        applied: Known applied generalised forces: motors and passive springs/dampers (n,).
        constraint_jac: Rows J_h of the constraints with unknown forces (m, n).
        foot_jac: Position Jacobian of the swing-foot point (3, n).

    Returns:
        f, the force on the foot, world frame (3,) [N]; the force on the box is −f.
    """
    q, _ = np.linalg.qr(constraint_jac.T, mode="complete")
    basis = q[:, constraint_jac.shape[0]:]
    residual = mass_matrix @ qacc + bias - applied
    return np.linalg.lstsq((foot_jac @ basis).T, basis.T @ residual, rcond=1e-4)[0]


class DerivativeFilter:
    """Causal derivative of a vector signal through a first-order low-pass [unit/s].

    Args:
        size: Length of the signal vector.
        cutoff_hz: Cut-off of the low-pass applied before differencing [Hz].
    """

    def __init__(self, size: int, cutoff_hz: float) -> None:
        self.tau = 1.0 / (2.0 * np.pi * cutoff_hz)
        self._value = np.zeros(size)
        self._time: float | None = None
        self.derivative = np.zeros(size)

    def update(self, t: float, value: np.ndarray) -> np.ndarray:
        """Add a sample at time t [s]; return the current derivative estimate."""
        if self._time is None:
            self._value = np.array(value, float)
        elif t > self._time:
            alpha = (t - self._time) / (self.tau + (t - self._time))
            filtered = self._value + alpha * (value - self._value)
            self.derivative = (filtered - self._value) / (t - self._time)
            self._value = filtered
        self._time = t
        return self.derivative


class RobotSignals(NamedTuple):
    """The robot's own signals of one control tick, from which the interaction force is estimated.

    Attributes:
        t: Time [s].
        com: COM position (3,) [m].
        com_velocity: COM velocity (3,) [m/s].
        pivot_xy: Stance pivot x, y [m].
        tracking_error: Swing-foot position tracking error norm [m].
        foot_xy: Swing foot's front end x, y [m] (where it meets a box).
        foot_jacobian: Swing-foot position Jacobian w.r.t. the swing motors (3, k), or None.
        pd_torque: Swing-leg joint PD torque, feed-forward excluded (k,) [N·m], or None.
        foot_force: Inverse-dynamics force on the swing foot (3,) [N]
            (:func:`contact_force_from_residual`), or None.
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    pivot_xy: np.ndarray
    tracking_error: float
    foot_xy: np.ndarray
    foot_jacobian: np.ndarray | None = None
    pd_torque: np.ndarray | None = None
    foot_force: np.ndarray | None = None


@dataclass(frozen=True)
class BoxEstimates:
    """Estimates of one box, by estimator name."""

    by_method: dict[str, MassEstimate]

    @property
    def best(self) -> MassEstimate:
        """The estimate the priority order uses."""
        return self.by_method[BEST_ESTIMATOR]


class OnlineEstimator:
    """Interaction force, contact windows and masses of the boxes being probed.

    Args:
        robot_mass: Total robot mass [kg].
        lam: H-LIP λ = √(g/z0) [1/s].
        frictions: Box–floor μ per box (known to the controller).
        cutoff_hz: Low-pass cutoff of the COM and box accelerations [Hz].
        priority_margin: Relative mass margin before two boxes swap priority.
        gamma: Blend weight of the paper's estimate f̂ = γ f_cm + (1 − γ) f_imp.
        force_scale: Calibration factor applied to the force the mass estimators record.

    Attributes:
        dropped_samples: Planner ticks whose force estimate was not finite (e.g. a singular
            swing-foot Jacobian); they are not recorded, so a box may end with no samples and
            an unknown mass.
    """

    def __init__(self, robot_mass: float, lam: float, frictions: Sequence[float],
                 cutoff_hz: float = 10.0, priority_margin: float = 0.2,
                 gamma: float = 0.5, force_scale: float = 1.0) -> None:
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        if not force_scale > 0.0:
            raise ValueError(f"force_scale must be > 0, got {force_scale!r}")
        self.gamma = gamma
        self.force_scale = force_scale
        self.mass = robot_mass
        self.lam = lam
        self.frictions = tuple(frictions)
        n = len(self.frictions)
        self._com_acc = DerivativeFilter(3, cutoff_hz)
        self._box_acc = DerivativeFilter(3 * n, cutoff_hz)
        self.detectors = [ContactDetector() for _ in range(n)]
        self.recorder = WindowRecorder()
        self.estimates: dict[int, BoxEstimates] = {}
        self.priority = PriorityOrder(margin=priority_margin)
        self.order: tuple[int, ...] = tuple(range(n))
        self.force = np.zeros(3)
        self.force_paper = np.zeros(3)
        self.force_cm = np.zeros(3)
        self.force_imp = np.zeros(3)
        self.force_id = np.zeros(3)
        self.in_contact = np.zeros(n, bool)
        self.dropped_samples = 0

    def update(self, signals: RobotSignals, box_positions: np.ndarray,
               box_velocities: np.ndarray, box_half_sizes: np.ndarray,
               probed_box: int | None = None) -> np.ndarray:
        """One control tick: force estimate, contact detection and window recording.

        Args:
            signals: The robot's own signals this tick.
            box_positions: Perceived box centres (n, 3) [m].
            box_velocities: Perceived box linear velocities (n, 3) [m/s].
            box_half_sizes: Half footprint extents (n, 2) along the box's own axes, taken as
                axis-aligned here (the probed boxes are not turned) [m].
            probed_box: The box being probed (kick or settle); only its contact is detected
                and recorded (a touch while walking past is not a measurement), None for none.

        Returns:
            The estimated force on the box being touched, world frame (3,) [N]: the reaction
            of the inverse-dynamics force when the signals carry one, else the paper's blend.
        """
        t, com, com_vel, pivot_xy = signals.t, signals.com, signals.com_velocity, signals.pivot_xy
        foot_jacobian, pd_torque = signals.foot_jacobian, signals.pd_torque
        foot_force_id, tracking_error, foot_xy = (signals.foot_force, signals.tracking_error,
                                                  signals.foot_xy)
        acc = self._com_acc.update(t, com_vel)
        box_acc = self._box_acc.update(t, box_velocities.reshape(-1)).reshape(-1, 3)
        ground = np.array([self.mass * self.lam ** 2 * (com[0] - pivot_xy[0]),
                           self.mass * self.lam ** 2 * (com[1] - pivot_xy[1]),
                           self.mass * GRAVITY])
        self.force_cm = centroidal_interaction_force(self.mass, acc, ground, GRAVITY)
        if foot_jacobian is not None and pd_torque is not None:
            jjt = foot_jacobian @ foot_jacobian.T
            try:
                self.force_imp = np.linalg.solve(jjt, foot_jacobian @ pd_torque)
            except np.linalg.LinAlgError:  # a singular foot Jacobian: no impedance estimate
                self.force_imp = np.full(3, np.nan)
        self.force_paper = blend(self.force_cm, self.force_imp, self.gamma)
        if foot_force_id is not None:
            self.force_id = -np.asarray(foot_force_id, float)
            self.force = self.force_id
        else:
            self.force = self.force_paper
        if not np.isfinite(self.force).all():
            # Degrade, do not fail: a sample that cannot be trusted is not recorded (the
            # windows keep their state), and the count is reported.
            self.dropped_samples += 1
            return self.force
        for i, detector in enumerate(self.detectors):
            if i != probed_box:
                self.in_contact[i] = False
                detector.reset()
                self.recorder.update(i, False, t, self.force, box_velocities[i, :2],
                                     box_acc[i, :2])
                continue
            gap = np.maximum(np.abs(foot_xy - box_positions[i, :2]) - box_half_sizes[i], 0.0)
            distance = float(np.hypot(gap[0], gap[1]))
            speed = float(np.hypot(box_velocities[i, 0], box_velocities[i, 1]))
            active = detector.update(t, tracking_error, speed, distance)
            self.in_contact[i] = active
            self.recorder.update(i, active, t, self.force_scale * self.force,
                                 box_velocities[i, :2], box_acc[i, :2])
        return self.force

    def finish_box(self, box: int) -> BoxEstimates:
        """Estimate a box's mass from everything recorded for it, and update the priority."""
        window = self.recorder.window(box) if self.recorder.n_samples(box) else None
        by_method = {}
        for method in ESTIMATORS:
            if window is None:
                by_method[method] = MassEstimate.unknown(method)
            else:
                by_method[method] = estimate_from_samples(window, self.frictions[box], method,
                                                          cutoff_hz=20.0)
        self.estimates[box] = BoxEstimates(by_method)
        known = {i: (self.estimates[i].best if i in self.estimates
                     else MassEstimate.unknown(BEST_ESTIMATOR))
                 for i in range(len(self.frictions))}
        self.order = self.priority.update(known)
        return self.estimates[box]
