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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from scipy.linalg import lapack

from safewalk.estimation.force import (
    ContactDetector,
    WindowRecorder,
    centroidal_force_nb,
)
from safewalk.estimation.mass import (
    BEST_ESTIMATOR,
    ESTIMATORS,
    MassEstimate,
    estimate_from_samples,
)
from safewalk.estimation.priority import PriorityOrder
from safewalk.geometry import GRAVITY
from safewalk.kernel_types import F1, F1_RO, F2, F2_RO, F8, I8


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

    Raises:
        numpy.linalg.LinAlgError: LAPACK failed (bad input or no SVD convergence).
    """
    basis = _complete_q(constraint_jac.T)[:, constraint_jac.shape[0]:]
    residual = mass_matrix @ qacc + bias - applied
    return _lstsq((foot_jac @ basis).T, basis.T @ residual, rcond=1e-4)


# np.linalg.qr and np.linalg.lstsq wrap these LAPACK calls in several times their cost on
# matrices this small. The calls below are theirs (dgeqrf, dorgqr on the zero-padded factor,
# dgelsd with its optimal workspace), so the results are the same to the bit.
def _complete_q(a: np.ndarray) -> np.ndarray:
    """Q (n, n) of the complete QR factorisation of ``a`` (n, m), n ≥ m, C-ordered."""
    n, m = a.shape
    factor, tau, _, info = lapack.dgeqrf(a)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgeqrf failed with info {info}")
    q = np.zeros((n, n), order="F")
    q[:, :m] = factor
    q, _, info = lapack.dorgqr(q, tau, lwork=max(1, 32 * n), overwrite_a=True)
    if info != 0:
        raise np.linalg.LinAlgError(f"dorgqr failed with info {info}")
    # C order as np.linalg.qr returns it: the products with Q then take the same BLAS path.
    return np.ascontiguousarray(q)


@functools.cache
def _gelsd_workspace(m: int, n: int) -> tuple[int, int]:
    """Optimal ``(lwork, liwork)`` of dgelsd for an (m, n) system with one right-hand side."""
    work, iwork, info = lapack.dgelsd_lwork(m, n, 1, -1.0)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgelsd workspace query failed with info {info}")
    return int(work), int(iwork)


def _lstsq(a: np.ndarray, b: np.ndarray, rcond: float) -> np.ndarray:
    """``np.linalg.lstsq(a, b, rcond)[0]`` for one right-hand side b (m,): x (n,)."""
    m, n = a.shape
    rhs = np.zeros((max(m, n), 1), order="F")
    rhs[:m, 0] = b
    lwork, liwork = _gelsd_workspace(m, n)
    x, _, _, info = lapack.dgelsd(np.asfortranarray(a), rhs, lwork, liwork, cond=rcond,
                                  overwrite_a=True, overwrite_b=True)
    if info != 0:
        raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")
    return x[:n, 0].copy()


@numba.njit((F1, F1, F1_RO, F8), cache=True)
def low_pass_step_nb(value: np.ndarray, previous: np.ndarray, sample: np.ndarray,
                     alpha: float) -> None:
    """One step of :class:`DerivativeFilter`'s low-pass, in place: y_prev ← y, y ← y + α (x − y).

    Args:
        value: The filtered value y (n,), updated.
        previous: Receives the value before the step (n,).
        sample: The new sample x (n,).
        alpha: Filter gain α = Δt / (τ + Δt).

    Raises:
        ValueError: The arrays differ in length.
    """
    n = value.shape[0]
    if previous.shape[0] != n or sample.shape[0] != n:
        raise ValueError("low_pass_step_nb: value, previous and sample differ in length")
    for i in range(n):
        previous[i] = value[i]
        value[i] = value[i] + alpha * (sample[i] - value[i])


@numba.njit((F2, F1), cache=True)
def impedance_force_nb(foot_jacobian: np.ndarray, pd_torque: np.ndarray) -> np.ndarray:
    """The paper's impedance estimate on the joint side, f_imp = (J Jᵀ)⁻¹ J τ_PD (3,) [N].

    NaN when J Jᵀ is singular (or J, τ are not finite): no impedance estimate this tick.

    Args:
        foot_jacobian: Swing-foot Jacobian J w.r.t. the swing motors (3, k).
        pd_torque: Swing-leg joint PD torque τ_PD (k,) [N·m].

    Raises:
        ValueError: Mismatched shapes.
    """
    if foot_jacobian.shape[0] != 3 or foot_jacobian.shape[1] != pd_torque.shape[0]:
        raise ValueError("impedance_force_nb: foot_jacobian must be (3, k) for pd_torque (k,)")
    jac = np.ascontiguousarray(foot_jacobian)
    jjt = jac @ jac.T
    rhs = jac @ np.ascontiguousarray(pd_torque)
    try:
        return np.linalg.solve(jjt, rhs)
    except Exception:  # singular, or NaN input
        return np.full(3, np.nan)


@numba.njit((F8, F8, F8, F8, F1, F1, F1, F1), cache=True)
def interaction_forces_nb(lip_stiffness: float, mass: float, gravity: float, gamma: float,
                          com: np.ndarray, pivot_xy: np.ndarray, com_acc: np.ndarray,
                          force_imp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centroidal estimate and the paper's blend of one tick (module docstring).

    f_ground = (m λ² (c − p)_x, m λ² (c − p)_y, m g), f_cm = f_ground − m (c̈ − g_vec)
    (`centroidal_force_nb`), f̂ = γ f_cm + (1 − γ) f_imp (`force.blend`). The checks are those
    of ``force.centroidal_interaction_force`` and ``force.blend``, in their order.

    Args:
        lip_stiffness: m λ² [N/m].
        mass: Robot mass m [kg].
        gravity: g [m/s²].
        gamma: Blend weight γ.
        com: COM position (3,) [m].
        pivot_xy: Stance pivot x, y (2,) [m].
        com_acc: COM acceleration c̈ (3,) [m/s²].
        force_imp: Impedance estimate f_imp (3,) [N].

    Returns:
        ``(f_cm, f̂)``, forces on the box (3,) [N].

    Raises:
        ValueError: A non-finite c̈, f_ground, f_cm or f_imp.
    """
    for k in range(3):
        if not math.isfinite(com_acc[k]):
            raise ValueError("com_acc contains NaN or inf")
    ground = np.array([lip_stiffness * (com[0] - pivot_xy[0]),
                       lip_stiffness * (com[1] - pivot_xy[1]), mass * gravity])
    for k in range(3):
        if not math.isfinite(ground[k]):
            raise ValueError("ground_force_nominal contains NaN or inf")
    force_cm = centroidal_force_nb(mass, com_acc, ground, gravity)
    for k in range(3):
        if not math.isfinite(force_cm[k]):
            raise ValueError("f_cm contains NaN or inf")
    for k in range(3):
        if not math.isfinite(force_imp[k]):
            raise ValueError("f_imp contains NaN or inf")
    force_paper = np.empty(3)
    for k in range(3):
        force_paper[k] = gamma * force_cm[k] + (1.0 - gamma) * force_imp[k]
    return force_cm, force_paper


@numba.njit((F1, F2_RO, F2, F2_RO, I8), cache=True)
def foot_box_proximity_nb(foot_xy: np.ndarray, box_positions: np.ndarray,
                          box_half_sizes: np.ndarray, box_velocities: np.ndarray,
                          box: int) -> tuple[float, float]:
    """Distance from the foot to a box's footprint and the box's horizontal speed.

    The footprint is taken axis-aligned: gap g = max(|f − c|_xy − half size, 0) per axis,
    distance ‖g‖; speed ‖v_xy‖ (NaN propagates through both).

    Args:
        foot_xy: Swing foot's front end x, y (2,) [m].
        box_positions: Box centres (n, 3) [m].
        box_half_sizes: Half footprint extents (n, 2) [m].
        box_velocities: Box velocities (n, 3) [m/s].
        box: The box.

    Returns:
        ``(distance [m], speed [m/s])``.

    Raises:
        ValueError: Mismatched shapes or a box index outside them.
    """
    n = box_positions.shape[0]
    if (foot_xy.shape[0] != 2 or box_half_sizes.shape[0] != n or box_velocities.shape[0] != n
            or box_positions.shape[1] < 2 or box_half_sizes.shape[1] != 2
            or box_velocities.shape[1] < 2 or not 0 <= box < n):
        raise ValueError("foot_box_proximity_nb: mismatched shapes or box index")
    gap = np.empty(2)
    for k in range(2):
        gap[k] = abs(foot_xy[k] - box_positions[box, k]) - box_half_sizes[box, k]
        if gap[k] < 0.0:
            gap[k] = 0.0
    return (math.hypot(gap[0], gap[1]),
            math.hypot(box_velocities[box, 0], box_velocities[box, 1]))


class DerivativeFilter:
    """Causal derivative of a vector signal through a first-order low-pass [unit/s].

    y ← y + α (x − y) with α = Δt / (τ + Δt), τ = 1 / (2π f_c), and the derivative
    ẏ = (y − y_prev) / Δt of the last step, formed only when read: most readers need it on
    few of the samples.

    Args:
        size: Length of the signal vector.
        cutoff_hz: Cut-off of the low-pass applied before differencing [Hz].
    """

    def __init__(self, size: int, cutoff_hz: float) -> None:
        self.tau = 1.0 / (2.0 * np.pi * cutoff_hz)
        self._value = np.zeros(size)
        self._previous = np.zeros(size)
        self._time: float | None = None
        self._dt: float | None = None  # the last step [s]; None before the second sample

    def update(self, t: float, value: np.ndarray) -> None:
        """Add a sample at time t [s]; one that does not move time on changes nothing."""
        if self._time is None:
            self._value = np.array(value, float)
            self._previous = np.empty_like(self._value)
        elif t > self._time:
            dt = t - self._time
            low_pass_step_nb(self._value, self._previous, value, dt / (self.tau + dt))
            self._dt = dt
        self._time = t

    @property
    def derivative(self) -> np.ndarray:
        """The derivative estimate after the last sample, a fresh array (zeros before two)."""
        if self._dt is None:
            return np.zeros(self._value.shape[0])
        return (self._value - self._previous) / self._dt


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
        if not (math.isfinite(robot_mass) and robot_mass > 0.0):
            raise ValueError(f"robot_mass must be finite and > 0, got {robot_mass!r}")
        self.gamma = gamma
        self.force_scale = force_scale
        self.mass = robot_mass
        self.lam = lam
        self._lip_stiffness = self.mass * self.lam ** 2  # m λ² [N/m]
        self.frictions = tuple(frictions)
        n = len(self.frictions)
        self._com_acc = DerivativeFilter(3, cutoff_hz)
        self._box_acc = DerivativeFilter(3 * n, cutoff_hz)
        self.detectors = [ContactDetector() for _ in range(n)]
        self.recorder = WindowRecorder()
        self.estimates: dict[int, BoxEstimates] = {}
        self.priority: PriorityOrder[int] = PriorityOrder(margin=priority_margin)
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
        t = signals.t
        self._com_acc.update(t, signals.com_velocity)
        self._box_acc.update(t, box_velocities.reshape(-1))
        if signals.foot_jacobian is not None and signals.pd_torque is not None:
            self.force_imp = impedance_force_nb(signals.foot_jacobian, signals.pd_torque)
        self.force_cm, self.force_paper = interaction_forces_nb(
            self._lip_stiffness, self.mass, GRAVITY, self.gamma, signals.com, signals.pivot_xy,
            self._com_acc.derivative, self.force_imp)
        if signals.foot_force is not None:
            self.force_id = -np.asarray(signals.foot_force, float)
            self.force = self.force_id
        else:
            self.force = self.force_paper
        force = self.force
        if not (math.isfinite(force[0]) and math.isfinite(force[1])
                and math.isfinite(force[2])):
            # Degrade, do not fail: a sample that cannot be trusted is not recorded (the
            # windows keep their state), and the count is reported.
            self.dropped_samples += 1
            return self.force
        for i, detector in enumerate(self.detectors):
            if i != probed_box:
                self.in_contact[i] = False
                detector.reset()
                self.recorder.close(i)
                continue
            distance, speed = foot_box_proximity_nb(signals.foot_xy, box_positions,
                                                    box_half_sizes, box_velocities, i)
            active = detector.update(t, signals.tracking_error, speed, distance)
            self.in_contact[i] = active
            if active:
                box_acc = self._box_acc.derivative.reshape(-1, 3)
                self.recorder.update(i, True, t, self.force_scale * self.force,
                                     box_velocities[i, :2], box_acc[i, :2])
            else:
                self.recorder.close(i)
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
