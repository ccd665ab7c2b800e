"""Disturbance observers (DOB) for the H-LIP step-to-step (S2S) stepping law.

Per plane the S2S plant with disturbances is (paper §3.3, ``docs/design.md`` §4.5)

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
(``docs/design.md`` §4.5): the correction instead moves the target orbit to the period-1 orbit
of the disturbed model, ``x' = x^H + M (B Δu + δ̂)``, ``M = (I − A)⁻¹``, and returns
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

**Closed-loop matrix.** Each observer's ``closed_loop_matrix`` builds the linear map of the
combined state (true plant, stepping law and observer designed on the nominal model) by running
the observer's own update code on linear functionals of the state (numpy row vectors instead of
floats), so the stability analysis (``safewalk.analysis.dob_stability``) cannot drift from the
implementation. :func:`make_observer` builds the observer a ``[controller.dob]`` table asks for.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.config import DOB_HOLDS, DobConfig, DobHold
from safewalk.gait.hlip import HlipModel

FloatArray = NDArray[np.float64]
# The update laws run on Python floats in the controller and on numpy row vectors (linear
# functionals of the closed-loop state) when the analysis builds the loop matrix.
Value = TypeVar("Value", float, FloatArray)

# P_n(z) = b₂ z / (z² − τ z + 1): relative degree 1 in the step index.
PLANT_RELATIVE_DEGREE = 1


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


def check_gain(gain: ArrayLike) -> FloatArray:
    """The stepping gain K [1, s] as a new (2,) array; ValueError unless 2 finite numbers."""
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
        y1, y2 = self._velocities
        return self._update(float(x_pre[1]), applied_step, y1, y2, self._stages)[0]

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
        y1, y2 = self._velocities
        c, self._stages = self._update(y, applied_step, y1, y2, self._stages)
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
        k = check_gain(gain)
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
        hold: DobHold = "velocity",
    ) -> None:
        if hold not in DOB_HOLDS:
            raise ValueError(f"controller.dob.hold must be one of {DOB_HOLDS}, got {hold!r}")
        self.model = model
        self.gain = check_gain(gain)
        self.hold = hold
        self.q_filter = QFilter.from_cutoff(cutoff_hz, model.step_period, order)
        a, b = model.A, model.B
        self._a = tuple(float(v) for v in a.ravel())
        self._b = (float(b[0]), float(b[1]))
        m = np.linalg.inv(np.eye(2) - a)  # I − A is invertible: A's eigenvalues are 1/μ, μ ≠ 1
        km = self.gain @ m
        # matched part d̂ = m_v · δ̂ with m_v = C M / (C M B): what B d̂ must be so that the rest
        # w⊥ = δ̂ − B d̂ leaves the pre-impact velocity of the shifted orbit unchanged.
        matched = m[1] / (m[1] @ b)
        g = -km if hold == "speed" else -matched - km + (km @ b) * matched
        # Python floats: the per-tick products on numpy scalars cost several times theirs.
        self._matched = (float(matched[0]), float(matched[1]))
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
        k = check_gain(gain)
        n = self.q_filter.order
        e = _basis(5 + 2 * n)
        c, (sp, sv) = self._update(e[:2], e[4], e[2:4], (e[5 : 5 + n], e[5 + n :]))
        u, p_next, v_next = _close_loop(plant, k, e[:2], c)
        return np.array([p_next, v_next, e[0], e[1], u, *sp, *sv])


def make_observer(config: DobConfig, model: HlipModel, gain: ArrayLike) -> StepObserver:
    """The disturbance observer of one plane that ``config`` asks for.

    Args:
        config: Observer parameters (``[controller.dob]``); ``kind`` must not be ``"off"``.
        model: Nominal H-LIP of the gait.
        gain: Stepping gain K [1, s] of the law the correction is added to.

    Returns:
        ``VelocityDob`` for ``"paper"``, ``StateDob`` for ``"state"``.

    Raises:
        ValueError: For ``kind = "off"``, which runs no observer.
    """
    if config.kind == "off":
        raise ValueError('controller.dob.kind "off" runs no observer')
    if config.kind == "paper":
        return VelocityDob(model, config.cutoff_hz, config.order)
    return StateDob(model, gain, config.cutoff_hz, config.order, config.hold)
