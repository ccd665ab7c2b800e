"""Disturbance observers (DOB) for the H-LIP step-to-step (S2S) stepping law.

Per plane the S2S plant with disturbances is (paper §3.3, DESIGN §3 item 5)

    x_{k+1} = A x_k + B (u_k + d_k) + w_k,   y_k = C x_k,   C = [0, 1],

with ``x_k = [p, v]`` the pre-impact state [m, m/s], ``u_k`` the step [m], ``d_k`` a disturbance
on the step (matched: it enters along B, e.g. a foot that lands off target) and ``w_k`` an
additive state disturbance (e.g. a push on the COM; in general not along B, "unmatched").

**Nominal transfer function.** A's first column equals −B (the impact shift and the DSP coast
act on p only, so ``A e₁ = e^{A_SSP T_SSP} e₁ = −B``), hence C adj(zI − A) B = b₂ z exactly and

    P_n(z) = C (zI − A)⁻¹ B = b₂ z / (z² − τ z + 1),   τ = tr A,  det A = 1.

P_n has relative degree 1 and its only zero is at z = 0, so its inverse is the FIR filter
``P_n⁻¹(z) = (z − τ + z⁻¹) / b₂`` with a one-step advance. By Cayley–Hamilton
(A² − τA + I = 0) the identity

    y_{k+1} − τ y_k + y_{k−1} = b₂ (u_k + d_k) + C w_k + C (A − τ I) w_{k−1}

holds for ANY initial state, so three consecutive velocities recover the total step input
u_k + d_k of the previous step exactly (:class:`VelocityInverse`).

**Q-filter.** ``Q(z) = z⁻¹ ((1 − a) / (1 − a z⁻¹))ⁿ``: an n-th order low-pass with unity DC gain
(Q(1) = 1), n poles at ``a ∈ [0, 1)`` and relative degree exactly 1, the least that makes
Q P_n⁻¹ causal (biproper). The z⁻¹ is the one-step delay of the inverse: the estimate for step
k − 1 becomes available when y_k is measured. ``a = exp(−2π f_c T)`` maps a cutoff f_c [Hz] of
each first-order section at the step period T; a meaningful cutoff lies below the step-rate
Nyquist 1/(2T) (≈1.43 Hz for T = 0.35 s).

**Paper's correction** (eq. cmd_dob): ``u_k = u^R_k + u^Q_{k−1} − P_y⁻¹(y^Q_{k−1})``. Our reading:
the superscript Q is filtering by the delay-free part Q₀ = ((1 − a)/(1 − a z⁻¹))ⁿ, the index
k − 1 is the causality delay (the inverse of step k − 1 needs y_k), u is the applied plant
input (u_{k−1} including its own correction) and P_y⁻¹ the nominal inverse from velocity to
step. Q₀ and P_n⁻¹ are linear and commute, so the correction is ``−d̂_{k−1}`` with
``d̂_{k−1} = Q₀[P_n⁻¹ y − u]_{k−1}``; on the nominal plant ``u_k = u^R_k − (Q d)_k`` and the
effective disturbance is (1 − Q) d, which vanishes in steady state. This is
:class:`VelocityDob`. It explains every velocity deviation as a step disturbance: for an
unmatched w that equivalent step does not cancel w (a constant per-step velocity kick on the
shipped gait ends with ≈1.9× the steady velocity error of the plain law).

**State-space variant** (:class:`StateDob`). The pre-impact state is measured in full, so the
2-D disturbance δ = B d + w is observable from the one-step residual
``r_{k−1} = x_k − A x_{k−1} − B u_{k−1}``; the reduced-order Luenberger observer of the augmented
system [x; δ] (δ constant) is ``δ̂ ← a δ̂ + (1 − a) r`` (for order 1; the same Q-filter as the
DOB otherwise, so the two variants compare at equal bandwidth). For order 1 this equals the
steady-state Kalman filter of a random-walk δ seen through white residual noise with
process/measurement variance ratio (1 − a)²/a. A scalar step cannot cancel a 2-D δ
(DESIGN §3.5): the correction instead moves the target orbit to the period-1 orbit of the
disturbed model, ``x' = x^H + M (B Δu + δ̂)``, ``M = (I − A)⁻¹``, and returns
``Δu + K (x^H − x')``. Two choices of the mean-step change Δu:

* ``hold="velocity"``: split δ̂ = B d̂ + w⊥ with C M w⊥ = 0 (w⊥ leaves the orbit's pre-impact
  velocity unchanged) and take Δu = −d̂: the matched part is cancelled by the step, as in the
  paper, and only the unmatched part shifts the target (in position). The pre-impact velocity
  converges to the target's; the mean commanded step moves by −d̂.
* ``hold="speed"``: Δu = 0, the whole δ̂ shifts the target: the mean commanded step stays
  u^H = v T, so a constant correction creates no speed bias (exact when ``applied_step`` is
  the realised foot displacement, so that δ̂ holds only COM forces); the pre-impact state
  settles at the disturbed orbit instead of x^H.

No observer can tell a landing error along B from a COM force along B from the S2S state
alone: pass the measured foot displacement as ``applied_step`` when it is available.

**Stability under mismatch.** :func:`closed_loop_spectral_radius` builds the linear map of the
combined state (true plant with other z0/T_SSP, stepping law and observer designed on the
nominal model) by running the observers' own update code on linear functionals of the state
(numpy row vectors instead of floats), so the analysis cannot drift from the implementation.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol, TypeVar

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from safewalk.gait.hlip import HlipModel, lqr_gain, p1_orbit, spectral_radius

FloatArray = NDArray[np.float64]
# The update laws run on Python floats in the controller and on numpy row vectors (linear
# functionals of the closed-loop state) when the analysis builds the loop matrix.
Value = TypeVar("Value", float, FloatArray)

# P_n(z) = b₂ z / (z² − τ z + 1): relative degree 1 in the step index.
PLANT_RELATIVE_DEGREE = 1
Hold = Literal["velocity", "speed"]
# Recommended defaults for the shipped gait (z0 0.85 m, T_SSP 0.35 s, LQR q (1, 0.5), r 4):
# the 2-D mismatch sweep keeps |z0 and T_SSP ratio − 1| ≤ 0.35 stable for the state variant
# while a constant disturbance is rejected to 10 % in ≈ 6 steps (≈ 2 s).
SHIPPED_CUTOFF_HZ = 0.4
SHIPPED_ORDER = 2
_HOLDS: tuple[str, ...] = ("velocity", "speed")


def _advance_stages(stages: Sequence[Value], value: Value, pole: float) -> tuple[Value, ...]:
    """One step of the cascade sᵢ ← a sᵢ + (1 − a) sᵢ₋₁ (s₀ = input) of unity-DC sections."""
    gain = 1.0 - pole
    out = []
    for stage in stages:
        value = pole * stage + gain * value
        out.append(value)
    return tuple(out)


@dataclass(frozen=True)
class QFilter:
    """Q-filter Q(z) = z⁻¹ ((1 − a) / (1 − a z⁻¹))ⁿ of the step-index DOB.

    Unity DC gain, n poles at ``a``, relative degree 1 = that of P_n, so Q P_n⁻¹ is causal.

    Attributes:
        pole: Per-step pole a ∈ [0, 1) (0: deadbeat Q = z⁻¹; → 1: slow) [-].
        order: Number n ≥ 1 of first-order sections [-].
    """

    pole: float
    order: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, int):
            raise ValueError(f"controller.dob.order must be an integer, got {self.order!r}")
        if self.order < PLANT_RELATIVE_DEGREE:
            raise ValueError(
                f"controller.dob.order must be >= {PLANT_RELATIVE_DEGREE} (the relative degree "
                f"of P_n), got {self.order}"
            )
        # Negative poles are stable but ring at the step rate: not a low-pass.
        if not (math.isfinite(self.pole) and 0.0 <= self.pole < 1.0):
            raise ValueError(
                f"Q-filter pole must be in [0, 1) (strictly inside the unit circle), "
                f"got {self.pole!r}"
            )

    @classmethod
    def from_cutoff(cls, cutoff_hz: float, step_period: float, order: int = 1) -> QFilter:
        """Q-filter from a cutoff frequency by pole matching, a = exp(−2π f_c T).

        Args:
            cutoff_hz: Cutoff f_c of each first-order section [Hz], in (0, 1/(2T)). The −3 dB
                frequency of the cascade is lower for n > 1.
            step_period: Step period T = T_SSP + T_DSP [s], > 0.
            order: Number of sections n ≥ 1.

        Returns:
            The filter.

        Raises:
            ValueError: If the cutoff is not below the step-rate Nyquist frequency, or the
                order is invalid; the message names the parameter.
        """
        if not (math.isfinite(step_period) and step_period > 0.0):
            raise ValueError(f"QFilter step_period must be finite and > 0, got {step_period!r}")
        nyquist = 0.5 / step_period
        if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < nyquist):
            raise ValueError(
                f"controller.dob.cutoff_hz must be in (0, {nyquist:.3g}) Hz for a "
                f"{step_period:.3g} s step, got {cutoff_hz!r}"
            )
        return cls(math.exp(-2.0 * math.pi * cutoff_hz * step_period), order)

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Q(z) = (1 − a)ⁿ z^{n−1} / (z − a)ⁿ as polynomial coefficients in descending z.

        Returns:
            ``(num, den)``, lengths n and n + 1.
        """
        num = np.zeros(self.order)
        num[0] = (1.0 - self.pole) ** self.order
        return num, np.poly(np.full(self.order, self.pole))

    @property
    def poles(self) -> FloatArray:
        """Poles of Q(z): a, n times."""
        return np.full(self.order, self.pole)


@dataclass(frozen=True)
class VelocityInverse:
    """Nominal inverse P_n⁻¹ from pre-impact velocity to step, an FIR filter.

    ``u_{k−1} + d_{k−1} = (y_k − τ y_{k−1} + det(A) y_{k−2}) / b₂`` with τ = tr A, b₂ = C B; exact
    on the nominal plant for any initial state (Cayley–Hamilton and C A B = τ b₂).

    Attributes:
        tau: tr A [-].
        det: det A (= 1 for the H-LIP) [-].
        b2: C B = second entry of B [1/s].
    """

    tau: float
    det: float
    b2: float

    @classmethod
    def from_model(cls, model: HlipModel) -> VelocityInverse:
        """Coefficients from the model's S2S matrices.

        Args:
            model: Nominal H-LIP.

        Returns:
            The inverse.
        """
        a, b = model.A, model.B
        return cls(float(np.trace(a)), float(np.linalg.det(a)), float(b[1]))

    def __call__(self, y_next: Value, y: Value, y_prev: Value) -> Value:
        """Step input [m] between the pre-impact velocities ``y`` and ``y_next`` [m/s]."""
        return (y_next - self.tau * y + self.det * y_prev) / self.b2


def velocity_transfer_function(model: HlipModel) -> tuple[FloatArray, FloatArray]:
    """Nominal P_n(z) = C (zI − A)⁻¹ B with C = [0, 1], from the model's A and B.

    For a 2×2 A, C adj(zI − A) B = b₂ z + (a₂₁ b₁ − a₁₁ b₂) and det(zI − A) = z² − tr(A) z + det A.
    The constant numerator term is zero for every H-LIP (A e₁ = −B).

    Args:
        model: H-LIP parameters.

    Returns:
        ``(num, den)`` in descending powers of z, lengths 2 and 3.
    """
    a, b = model.A, model.B
    num = np.array([b[1], a[1, 0] * b[0] - a[0, 0] * b[1]])
    den = np.array([1.0, -np.trace(a), np.linalg.det(a)])
    return num, den


class StepObserver(Protocol):
    """Interface shared by the observers: one call per step per plane."""

    model: HlipModel

    @property
    def matched_estimate(self) -> float:
        """Current step-equivalent (matched) disturbance estimate d̂ [m]."""

    def correction(self, x_pre: Sequence[float], applied_step: float) -> float:
        """Update with the step-k measurement and return the correction to add to u^R_k [m]."""

    def preview(self, x_pre: Sequence[float], applied_step: float) -> float:
        """The correction :meth:`correction` would return, without updating the state [m]."""

    def reset(self) -> None:
        """Forget all history (the next calls warm up again)."""

    def closed_loop_matrix(self, plant: HlipModel, gain: ArrayLike) -> FloatArray:
        """Linear map of the combined plant/observer state under the stepping law."""


def _check_gain(gain: ArrayLike) -> FloatArray:
    k = np.array(gain, dtype=float)
    if k.shape != (2,) or not np.all(np.isfinite(k)):
        raise ValueError(f"stepping gain must be 2 finite numbers, got {gain!r}")
    return k


def _basis(dim: int) -> list[FloatArray]:
    """Unit row vectors: the state variables as linear functionals of the state."""
    return list(np.eye(dim))


def _close_loop(
    plant: HlipModel, gain: FloatArray, x: Sequence[FloatArray], correction: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rows of u_k = K x_k + c_k and x_{k+1} = A_t x_k + B_t u_k (affine orbit terms dropped)."""
    u = gain[0] * x[0] + gain[1] * x[1] + correction
    a, b = plant.A, plant.B
    return (
        u,
        a[0, 0] * x[0] + a[0, 1] * x[1] + b[0] * u,
        a[1, 0] * x[0] + a[1, 1] * x[1] + b[1] * u,
    )


class VelocityDob:
    """The paper's output DOB on the pre-impact velocity: correction = u^Q_{k−1} − P_n⁻¹(y^Q)_{k−1}.

    Call :meth:`correction` once per step k with the measured pre-impact state x_k and the step
    u_{k−1} applied at the previous impact (after any clamping, so saturation cannot wind the
    filter up); add the result to u^R_k. The first two calls after :meth:`reset` only collect
    velocities and return 0.

    Args:
        model: Nominal H-LIP.
        cutoff_hz: Q-filter cutoff [Hz], in (0, 1/(2T)).
        order: Q-filter order n ≥ 1.
    """

    def __init__(self, model: HlipModel, cutoff_hz: float, order: int = 1) -> None:
        self.model = model
        self.q_filter = QFilter.from_cutoff(cutoff_hz, model.step_period, order)
        self.inverse = VelocityInverse.from_model(model)
        self.reset()

    def reset(self) -> None:
        """Forget the velocity history and the filter state."""
        self._velocities: tuple[float, ...] = ()  # (y_{k−1}, y_{k−2}), newest first
        self._stages: tuple[float, ...] = (0.0,) * self.q_filter.order

    @property
    def estimate(self) -> float:
        """Current filtered disturbance estimate d̂ [m] (step-equivalent)."""
        return self._stages[-1]

    @property
    def matched_estimate(self) -> float:
        """The estimate d̂ [m]: this DOB explains everything as a step disturbance."""
        return self.estimate

    def _update(
        self, y: Value, applied_step: Value, y1: Value, y2: Value, stages: Sequence[Value]
    ) -> tuple[Value, tuple[Value, ...]]:
        """d̂_{k−1} = Q₀[P_n⁻¹ y − u]_{k−1}; returns (correction −d̂, new filter stages)."""
        stages = _advance_stages(stages, self.inverse(y, y1, y2) - applied_step, self.q_filter.pole)
        return -stages[-1], stages

    def preview(self, x_pre: Sequence[float], applied_step: float) -> float:
        """Correction for the measurement without committing it (e.g. per planner tick).

        Args:
            x_pre: Pre-impact state [p, v] of step k [m, m/s]; only v is used.
            applied_step: Step u_{k−1} applied at the previous impact [m].

        Returns:
            Step correction [m].
        """
        if len(self._velocities) < 2:
            return -self.estimate
        return self._update(float(x_pre[1]), applied_step, *self._velocities, self._stages)[0]

    def correction(self, x_pre: Sequence[float], applied_step: float) -> float:
        """Update with the step-k measurement and return the correction to add to u^R_k.

        Args:
            x_pre: Measured pre-impact state [p, v] of step k [m, m/s]; only v is used.
            applied_step: Step u_{k−1} applied at the previous impact [m].

        Returns:
            Step correction −d̂_{k−1} [m].
        """
        y = float(x_pre[1])
        if len(self._velocities) < 2:
            self._velocities = (y, *self._velocities)
            return -self.estimate
        c, self._stages = self._update(y, applied_step, *self._velocities, self._stages)
        self._velocities = (y, self._velocities[0])
        return c

    def closed_loop_matrix(self, plant: HlipModel, gain: ArrayLike) -> FloatArray:
        """Linear map ξ_{k+1} = M ξ_k of the plant with this DOB and u = K x + correction.

        State ξ_k = [p_k, v_k, y_{k−1}, y_{k−2}, u_{k−1}, s₁ … s_n] (filter stages before the
        step-k update). Constant orbit and disturbance terms are dropped: they do not change
        the eigenvalues.

        Args:
            plant: True H-LIP (e.g. mismatched z0, T_SSP).
            gain: Stepping gain K [1, s], designed on the nominal model.

        Returns:
            M, shape (5 + n, 5 + n).
        """
        k = _check_gain(gain)
        e = _basis(5 + self.q_filter.order)
        c, stages = self._update(e[1], e[4], e[2], e[3], e[5:])
        u, p_next, v_next = _close_loop(plant, k, e[:2], c)
        return np.array([p_next, v_next, e[1], e[2], u, *stages])


class StateDob:
    """State-space disturbance estimator on the measured pre-impact state, with orbit shift.

    Estimates the 2-D disturbance δ̂ = B d̂ + w⊥ by low-pass filtering the one-step residual and
    returns the correction ``g · δ̂`` that moves the target to the disturbed period-1 orbit (see
    the module docstring for ``hold``). Call as :class:`VelocityDob`; the first call after
    :meth:`reset` only stores the state and returns 0.

    Args:
        model: Nominal H-LIP.
        gain: Stepping gain K [1, s] of the law the correction is added to.
        cutoff_hz: Observer cutoff [Hz], in (0, 1/(2T)).
        order: Observer filter order n ≥ 1 (1: the Luenberger observer with pole a).
        hold: ``"velocity"`` (cancel the matched part, keep the pre-impact velocity) or
            ``"speed"`` (keep the mean step, shift the whole orbit).
    """

    def __init__(
        self,
        model: HlipModel,
        gain: ArrayLike,
        cutoff_hz: float,
        order: int = 1,
        hold: Hold = "velocity",
    ) -> None:
        if hold not in _HOLDS:
            raise ValueError(f"controller.dob.hold must be one of {_HOLDS}, got {hold!r}")
        self.model = model
        self.gain = _check_gain(gain)
        self.hold = hold
        self.q_filter = QFilter.from_cutoff(cutoff_hz, model.step_period, order)
        a, b = model.A, model.B
        self._a = tuple(float(v) for v in a.ravel())
        self._b = (float(b[0]), float(b[1]))
        m = np.linalg.inv(np.eye(2) - a)  # I − A is invertible: A's eigenvalues are 1/μ, μ ≠ 1
        km = self.gain @ m
        # matched part d̂ = m_v · δ̂ with m_v = C M / (C M B): what B d̂ must be so that the rest
        # w⊥ = δ̂ − B d̂ leaves the pre-impact velocity of the shifted orbit unchanged.
        self._matched = m[1] / (m[1] @ b)
        g = -km if hold == "speed" else -self._matched - km + (km @ b) * self._matched
        self._g = (float(g[0]), float(g[1]))
        self.reset()

    def reset(self) -> None:
        """Forget the previous state and the filter state."""
        self._previous: tuple[float, float] | None = None
        zeros = (0.0,) * self.q_filter.order
        self._stages: tuple[tuple[float, ...], tuple[float, ...]] = (zeros, zeros)

    @property
    def estimate(self) -> tuple[float, float]:
        """Current 2-D disturbance estimate δ̂ = B d̂ + w⊥ [m, m/s]."""
        return self._stages[0][-1], self._stages[1][-1]

    @property
    def matched_estimate(self) -> float:
        """Step-equivalent matched part d̂ = C M δ̂ / (C M B) of the estimate [m]."""
        dp, dv = self.estimate
        return float(self._matched[0] * dp + self._matched[1] * dv)

    def _update(
        self,
        x: Sequence[Value],
        applied_step: Value,
        previous: Sequence[Value],
        stages: tuple[Sequence[Value], Sequence[Value]],
    ) -> tuple[Value, tuple[tuple[Value, ...], tuple[Value, ...]]]:
        """δ̂ = Q₀[x_k − A x_{k−1} − B u_{k−1}]; returns (correction g · δ̂, new stages)."""
        a00, a01, a10, a11 = self._a
        rp = x[0] - (a00 * previous[0] + a01 * previous[1] + self._b[0] * applied_step)
        rv = x[1] - (a10 * previous[0] + a11 * previous[1] + self._b[1] * applied_step)
        pole = self.q_filter.pole
        new = (_advance_stages(stages[0], rp, pole), _advance_stages(stages[1], rv, pole))
        return self._g[0] * new[0][-1] + self._g[1] * new[1][-1], new

    def _correction_now(self) -> float:
        dp, dv = self.estimate
        return self._g[0] * dp + self._g[1] * dv

    def preview(self, x_pre: Sequence[float], applied_step: float) -> float:
        """Correction for the measurement without committing it (e.g. per planner tick).

        Args:
            x_pre: Pre-impact state [p, v] of step k [m, m/s].
            applied_step: Step u_{k−1} applied at the previous impact [m].

        Returns:
            Step correction [m].
        """
        if self._previous is None:
            return self._correction_now()
        x = (float(x_pre[0]), float(x_pre[1]))
        return self._update(x, applied_step, self._previous, self._stages)[0]

    def correction(self, x_pre: Sequence[float], applied_step: float) -> float:
        """Update with the step-k measurement and return the correction to add to u^R_k.

        Args:
            x_pre: Measured pre-impact state [p, v] of step k [m, m/s].
            applied_step: Step u_{k−1} applied at the previous impact [m].

        Returns:
            Step correction g · δ̂_{k−1} [m].
        """
        x = (float(x_pre[0]), float(x_pre[1]))
        if self._previous is None:
            self._previous = x
            return self._correction_now()
        c, self._stages = self._update(x, applied_step, self._previous, self._stages)
        self._previous = x
        return c

    def closed_loop_matrix(self, plant: HlipModel, gain: ArrayLike) -> FloatArray:
        """Linear map ξ_{k+1} = M ξ_k of the plant with this estimator and u = K x + correction.

        State ξ_k = [p_k, v_k, p_{k−1}, v_{k−1}, u_{k−1}, sᵖ₁ … sᵖ_n, sᵛ₁ … sᵛ_n].

        Args:
            plant: True H-LIP (e.g. mismatched z0, T_SSP).
            gain: Stepping gain K [1, s] of the law (the correction keeps its own K).

        Returns:
            M, shape (5 + 2n, 5 + 2n).
        """
        k = _check_gain(gain)
        n = self.q_filter.order
        e = _basis(5 + 2 * n)
        c, (sp, sv) = self._update(e[:2], e[4], e[2:4], (e[5 : 5 + n], e[5 + n :]))
        u, p_next, v_next = _close_loop(plant, k, e[:2], c)
        return np.array([p_next, v_next, e[0], e[1], u, *sp, *sv])


def _actual_model(nominal: HlipModel, z0: float, t_ssp: float) -> HlipModel:
    return HlipModel(z0=z0, t_ssp=t_ssp, t_dsp=nominal.t_dsp, g=nominal.g)


def closed_loop_spectral_radius(
    nominal: HlipModel,
    actual_z0: float,
    actual_t_ssp: float,
    gain: ArrayLike,
    observer: StepObserver | None = None,
) -> float:
    """Spectral radius of the S2S closed loop on a mismatched plant.

    The true plant is the H-LIP with ``actual_z0`` and ``actual_t_ssp`` (T_DSP and g nominal);
    the stepping law u = u^H + K (x − x^H) and the observer use the nominal model. Without an
    observer the loop is A_t + B_t K; otherwise the combined plant/observer map of
    :meth:`StepObserver.closed_loop_matrix`. Schur stable ⇔ result < 1.

    Args:
        nominal: Model the law and the observer were designed on.
        actual_z0: True COM height [m].
        actual_t_ssp: True single-support duration [s].
        gain: Stepping gain K [1, s].
        observer: Observer designed on ``nominal``, or None for the plain law.

    Returns:
        max |eig| of the closed-loop map [-].

    Raises:
        ValueError: If the observer was designed on another model.
    """
    plant = _actual_model(nominal, actual_z0, actual_t_ssp)
    if observer is None:
        k = _check_gain(gain)
        return spectral_radius(plant.A + np.outer(plant.B, k))
    if observer.model != nominal:
        raise ValueError(f"observer was designed on {observer.model}, not on {nominal}")
    return spectral_radius(observer.closed_loop_matrix(plant, gain))


@dataclass(frozen=True)
class MismatchSweep:
    """Closed-loop spectral radius over a grid of model mismatch.

    Attributes:
        nominal: Nominal model.
        z0_ratios: True / nominal z0, shape (m,) [-].
        t_ssp_ratios: True / nominal T_SSP, shape (l,) [-].
        radii: Spectral radius, shape (l, m): rows T_SSP ratio, columns z0 ratio [-].
    """

    nominal: HlipModel
    z0_ratios: FloatArray
    t_ssp_ratios: FloatArray
    radii: FloatArray

    @property
    def stable_fraction(self) -> float:
        """Fraction of the grid with ρ < 1 [-]."""
        return float(np.mean(self.radii < 1.0))

    def stable_box(self) -> float:
        """Largest h such that every grid point with both |ratio − 1| ≤ h is stable [-].

        Returns:
            Half-width h of the all-stable square around the nominal point (grid resolution;
            0 when a point next to the nominal is unstable, −1 if the nominal is unstable).
        """
        dz, dt = np.meshgrid(np.abs(self.z0_ratios - 1.0), np.abs(self.t_ssp_ratios - 1.0))
        dist = np.maximum(dz, dt)
        unstable = dist[self.radii >= 1.0]
        inside = dist[dist < (unstable.min() if unstable.size else np.inf)]
        return float(inside.max()) if inside.size else -1.0


def sweep_mismatch(
    nominal: HlipModel,
    gain: ArrayLike,
    observer: StepObserver | None = None,
    z0_ratios: ArrayLike | None = None,
    t_ssp_ratios: ArrayLike | None = None,
) -> MismatchSweep:
    """Closed-loop spectral radius on a grid of z0 and T_SSP mismatch.

    Args:
        nominal: Model the law and the observer were designed on.
        gain: Stepping gain K [1, s].
        observer: Observer, or None for the plain law.
        z0_ratios: True / nominal z0 values; default 51 points in [0.5, 1.5].
        t_ssp_ratios: True / nominal T_SSP values; default 51 points in [0.5, 1.5].

    Returns:
        The sweep.
    """
    zr = np.linspace(0.5, 1.5, 51) if z0_ratios is None else np.asarray(z0_ratios, float)
    tr = np.linspace(0.5, 1.5, 51) if t_ssp_ratios is None else np.asarray(t_ssp_ratios, float)
    radii = np.array(
        [
            [
                closed_loop_spectral_radius(
                    nominal, nominal.z0 * z, nominal.t_ssp * t, gain, observer
                )
                for z in zr
            ]
            for t in tr
        ]
    )
    return MismatchSweep(nominal, zr, tr, radii)


@dataclass(frozen=True)
class MismatchMargin:
    """Stability margin of one design against one-parameter mismatch.

    Attributes:
        rho_nominal: Spectral radius without mismatch [-].
        z0_ratio: (low, high) true/nominal z0 interval around 1 with ρ < 1, T_SSP nominal [-].
        t_ssp_ratio: (low, high) true/nominal T_SSP interval around 1 with ρ < 1, z0 nominal [-].
    """

    rho_nominal: float
    z0_ratio: tuple[float, float]
    t_ssp_ratio: tuple[float, float]


def _stable_interval(
    radius: Callable[[float], float], bounds: tuple[float, float]
) -> tuple[float, float]:
    """Interval around ratio 1 where radius(ratio) < 1: scan outward, then refine the edge."""
    ends = []
    for edge in bounds:
        ratios = np.linspace(1.0, edge, 100)
        for inner, outer in itertools.pairwise(ratios):
            if radius(outer) >= 1.0:
                ends.append(scipy.optimize.brentq(lambda r: radius(r) - 1.0, inner, outer))
                break
        else:
            ends.append(float(edge))  # stable up to the search bound
    return ends[0], ends[1]


def mismatch_margin(
    nominal: HlipModel,
    gain: ArrayLike,
    observer: StepObserver | None = None,
    bounds: tuple[float, float] = (0.25, 4.0),
) -> MismatchMargin:
    """Stable intervals of the z0 ratio and the T_SSP ratio, one parameter at a time.

    Args:
        nominal: Model the law and the observer were designed on.
        gain: Stepping gain K [1, s].
        observer: Observer, or None for the plain law.
        bounds: Search range of the ratio (low < 1 < high) [-]; an end equal to a bound means
            stable up to it.

    Returns:
        The margin.
    """
    rho = closed_loop_spectral_radius(nominal, nominal.z0, nominal.t_ssp, gain, observer)
    z0 = _stable_interval(
        lambda r: closed_loop_spectral_radius(
            nominal, nominal.z0 * r, nominal.t_ssp, gain, observer
        ),
        bounds,
    )
    t_ssp = _stable_interval(
        lambda r: closed_loop_spectral_radius(
            nominal, nominal.z0, nominal.t_ssp * r, gain, observer
        ),
        bounds,
    )
    return MismatchMargin(rho, z0, t_ssp)


def plot_stability_region(path: str | Path, sweeps: Mapping[str, MismatchSweep]) -> Path:
    """Write a PNG of ρ over the mismatch grid, one panel per design, ρ = 1 contour marked.

    Uses matplotlib's Agg canvas directly (no global backend switch).

    Args:
        path: Output PNG path.
        sweeps: Panel title → sweep (e.g. "no DOB", "paper DOB", "state DOB").

    Returns:
        The written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.6 * len(sweeps), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(sweeps), squeeze=False)[0]
    levels = np.linspace(0.0, 1.6, 17)
    image = None
    for ax, (title, sweep) in zip(axes, sweeps.items(), strict=True):
        z0 = sweep.nominal.z0 * sweep.z0_ratios
        t_ssp = sweep.nominal.t_ssp * sweep.t_ssp_ratios
        image = ax.contourf(z0, t_ssp, np.clip(sweep.radii, 0.0, 1.6), levels, cmap="viridis")
        ax.contour(z0, t_ssp, sweep.radii, [1.0], colors="red", linewidths=2.0)
        ax.contourf(z0, t_ssp, sweep.radii, [1.0, np.inf], colors="none", hatches=["//"])
        ax.plot(sweep.nominal.z0, sweep.nominal.t_ssp, "w*", ms=14, mec="k", label="nominal")
        ax.set_title(
            f"{title}\nstable (ρ < 1) on {100 * sweep.stable_fraction:.0f}% of the grid; "
            f"red: ρ = 1, hatched: ρ ≥ 1",
            fontsize=9,
        )
        ax.set_xlabel(f"true COM height z0 [m] (nominal {sweep.nominal.z0:g} m)")
        ax.set_ylabel(f"true single support T_SSP [s] (nominal {sweep.nominal.t_ssp:g} s)")
        ax.legend(loc="upper right")
    fig.colorbar(image, ax=list(axes), label="closed-loop spectral radius ρ [-]")
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


@dataclass(frozen=True)
class S2SRun:
    """Trajectory of the linear S2S closed loop.

    Attributes:
        states: Pre-impact states x_0 … x_N, shape (N + 1, 2) [m, m/s].
        steps: Commanded steps u_0 … u_{N−1} incl. corrections, shape (N,) [m].
        corrections: Observer corrections, shape (N,) [m].
        realized_steps: Foot displacements u + d, shape (N,) [m].
        target_state: Target pre-impact state x^H [m, m/s].
        target_step: Target step u^H [m].
    """

    states: FloatArray
    steps: FloatArray
    corrections: FloatArray
    realized_steps: FloatArray
    target_state: FloatArray
    target_step: float

    @property
    def errors(self) -> FloatArray:
        """x_k − x^H, shape (N + 1, 2) [m, m/s]."""
        return self.states - self.target_state


def simulate_s2s(
    nominal: HlipModel,
    gain: ArrayLike,
    velocity: float,
    steps: int,
    observer: StepObserver | None = None,
    plant: HlipModel | None = None,
    d: ArrayLike | None = None,
    w: ArrayLike | None = None,
    x0: ArrayLike | None = None,
) -> S2SRun:
    """Run x_{k+1} = A_t x_k + B_t (u_k + d_k) + w_k with u_k = u^H + K (x_k − x^H) + c_k.

    The target is the nominal period-1 orbit at ``velocity``; c_k comes from ``observer``
    (reset first) fed with x_k and u_{k−1}.

    Args:
        nominal: Model of the law, the orbit and the observer.
        gain: Stepping gain K [1, s].
        velocity: Orbit velocity [m/s].
        steps: Number of steps N.
        observer: Observer, or None.
        plant: True model; default ``nominal``.
        d: Matched disturbance per step, scalar or shape (N,) [m]; default 0.
        w: Unmatched disturbance per step, shape (2,) or (N, 2) [m, m/s]; default 0.
        x0: Initial pre-impact state; default the target state.

    Returns:
        The run.
    """
    true = nominal if plant is None else plant
    k = _check_gain(gain)
    x_target, u_target = p1_orbit(nominal, velocity)
    d_k = np.broadcast_to(np.asarray(0.0 if d is None else d, float), (steps,))
    w_k = np.broadcast_to(np.asarray(0.0 if w is None else w, float), (steps, 2))
    states = np.empty((steps + 1, 2))
    states[0] = x_target if x0 is None else np.asarray(x0, float)
    commanded = np.empty(steps)
    corrections = np.zeros(steps)
    if observer is not None:
        observer.reset()
    previous = u_target
    for i in range(steps):
        x = states[i]
        if observer is not None:
            corrections[i] = observer.correction(x, previous)
        commanded[i] = u_target + k @ (x - x_target) + corrections[i]
        states[i + 1] = true.A @ x + true.B * (commanded[i] + d_k[i]) + w_k[i]
        previous = commanded[i]
    return S2SRun(states, commanded, corrections, commanded + d_k, x_target, u_target)


@dataclass(frozen=True)
class RunSummary:
    """Scores of one closed-loop run.

    Attributes:
        final_error: x_N − x^H [m, m/s].
        rms_error: RMS over steps of the velocity error v − v^H [m/s].
        speed_error: Mean COM speed over the last half − orbit velocity [m/s]; the COM advances
            one realised step per step on a periodic orbit.
        max_correction: Largest |c_k| [m].
    """

    final_error: FloatArray
    rms_error: float
    speed_error: float
    max_correction: float


def compare_observers(
    nominal: HlipModel,
    gain: ArrayLike,
    observers: Mapping[str, StepObserver | None],
    velocity: float = 0.3,
    steps: int = 60,
    plant: HlipModel | None = None,
    d: ArrayLike | None = None,
    w: ArrayLike | None = None,
) -> dict[str, RunSummary]:
    """Score observers on the same linear S2S scenario (see :func:`simulate_s2s`).

    Args:
        nominal: Model of the law, the orbit and the observers.
        gain: Stepping gain K [1, s].
        observers: Name → observer (None for the plain law).
        velocity: Orbit velocity [m/s].
        steps: Number of steps.
        plant: True model; default ``nominal``.
        d: Matched disturbance per step [m].
        w: Unmatched disturbance per step [m, m/s].

    Returns:
        Name → summary.
    """
    period = (nominal if plant is None else plant).step_period
    out = {}
    for name, observer in observers.items():
        run = simulate_s2s(nominal, gain, velocity, steps, observer, plant, d, w)
        tail = run.realized_steps[steps // 2 :]
        out[name] = RunSummary(
            final_error=run.errors[-1],
            rms_error=float(np.sqrt(np.mean(run.errors[:, 1] ** 2))),
            speed_error=float(np.mean(tail) / period - velocity),
            max_correction=float(np.max(np.abs(run.corrections))),
        )
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """Print the mismatch margins of the shipped gait and write the stability plot.

    Usage: ``python -m safewalk.gait.dob [out.png]``.

    Args:
        argv: Arguments (default: ``sys.argv[1:]``); the first is the PNG path.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    model = HlipModel(z0=0.85, t_ssp=0.35)
    gain = lqr_gain(model, (1.0, 0.5), 4.0)
    designs: dict[str, StepObserver | None] = {
        "no DOB": None,
        "paper DOB": VelocityDob(model, SHIPPED_CUTOFF_HZ, SHIPPED_ORDER),
        "state DOB": StateDob(model, gain, SHIPPED_CUTOFF_HZ, SHIPPED_ORDER),
        "state DOB, speed hold": StateDob(model, gain, SHIPPED_CUTOFF_HZ, SHIPPED_ORDER, "speed"),
    }
    sweeps = {}
    for name, observer in designs.items():
        margin = mismatch_margin(model, gain, observer)
        sweeps[name] = sweep_mismatch(model, gain, observer)
        print(
            f"{name:22s} rho {margin.rho_nominal:.3f}  "
            f"stable z0 ratio ({margin.z0_ratio[0]:.3f}, {margin.z0_ratio[1]:.3f})  "
            f"T_SSP ratio ({margin.t_ssp_ratio[0]:.3f}, {margin.t_ssp_ratio[1]:.3f})  "
            f"2-D box ±{sweeps[name].stable_box():.2f}  "
            f"grid stable {100 * sweeps[name].stable_fraction:.0f}%"
        )
    # Scenarios: a landing error, a COM velocity kick each step, a 10 % low true z0.
    scenarios = {
        "matched d = 3 cm": {"d": 0.03},
        "unmatched w = [0, 5 cm/s]": {"w": (0.0, 0.05)},
        "true z0 0.9 x nominal": {"plant": HlipModel(z0=0.9 * model.z0, t_ssp=model.t_ssp)},
    }
    for title, scenario in scenarios.items():
        print(title)
        for name, summary in compare_observers(model, gain, designs, **scenario).items():
            print(
                f"  {name:22s} final error p {1e3 * summary.final_error[0]:+7.2f} mm "
                f"v {1e3 * summary.final_error[1]:+7.2f} mm/s  rms v {1e3 * summary.rms_error:6.2f}"
                f" mm/s  speed error {1e3 * summary.speed_error:+7.2f} mm/s  "
                f"max |c| {1e3 * summary.max_correction:6.2f} mm"
            )
    if args:
        print(plot_stability_region(args[0], sweeps))


if __name__ == "__main__":
    main()
