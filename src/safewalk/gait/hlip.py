"""Hybrid Linear Inverted Pendulum (H-LIP) step-to-step model, orbits and stepping gains.

Per plane (sagittal or frontal) the H-LIP state is ``x = [p, v]``: ``p`` the centre-of-mass
(COM) position relative to the stance foot [m], ``v`` the COM velocity [m/s]. The step-to-step
(S2S) map is written for the PRE-impact state ``x_k`` (end of single support, SSP) and the step
``u_k`` = new stance foot − old stance foot [m]:

    x_{k+1} = A x_k + B u_k,
    A = e^{A_SSP T_SSP} [[1, T_DSP], [0, 1]],   B = e^{A_SSP T_SSP} [−1, 0]ᵀ,
    A_SSP = [[0, 1], [λ², 0]],   λ = √(g / z0).

Reading of the map: at impact the reference point moves to the new foot (p ← p − u), the
double support (DSP) lets the COM coast at constant velocity for T_DSP (p̈ = 0), then the SSP
pendulum p̈ = λ²p runs for T_SSP. Both shifts act on ``p`` only, so their order is immaterial.

A discrete map is stable when its spectral radius is below one (Schur), which is what the
paper's "Hurwitz" must mean for ``A + B K`` (``docs/design.md`` §4.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import cast, overload

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from safewalk.geometry import GRAVITY, Coordinates

FloatArray = NDArray[np.float64]
# lip_flow returns floats for scalar inputs and arrays otherwise.
FloatOrArray = float | FloatArray


def _read_only(array: FloatArray) -> FloatArray:
    """Mark an array read-only so a cached model matrix cannot be mutated by a caller."""
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class HlipModel:
    """Parameters of the H-LIP of one walking gait.

    Attributes:
        z0: Constant COM height of the pendulum [m], > 0.
        t_ssp: Single-support duration T_SSP [s], > 0.
        t_dsp: Double-support duration T_DSP [s], ≥ 0 (0 gives the plain LIP).
        g: Gravitational acceleration [m/s²], > 0.
    """

    z0: float
    t_ssp: float
    t_dsp: float = 0.0
    g: float = GRAVITY

    def __post_init__(self) -> None:
        for name in ("z0", "t_ssp", "g"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"HlipModel.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.t_dsp) and self.t_dsp >= 0.0):
            raise ValueError(f"HlipModel.t_dsp must be finite and >= 0, got {self.t_dsp!r}")

    @property
    def lam(self) -> float:
        """Pendulum rate λ = √(g / z0) [1/s]."""
        return math.sqrt(self.g / self.z0)

    @property
    def step_period(self) -> float:
        """Duration of one step T = T_SSP + T_DSP [s]."""
        return self.t_ssp + self.t_dsp

    @cached_property
    def _ssp_transition(self) -> FloatArray:
        """Closed-form e^{A_SSP T_SSP} = [[cosh, sinh/λ], [λ sinh, cosh]] of λ T_SSP."""
        lam = self.lam
        c = math.cosh(lam * self.t_ssp)
        s = math.sinh(lam * self.t_ssp)
        return _read_only(np.array([[c, s / lam], [lam * s, c]]))

    @cached_property
    def A(self) -> FloatArray:
        """S2S state matrix A^H = e^{A_SSP T_SSP} [[1, T_DSP], [0, 1]], shape (2, 2), read-only."""
        dsp = np.array([[1.0, self.t_dsp], [0.0, 1.0]])
        return _read_only(self._ssp_transition @ dsp)

    @cached_property
    def B(self) -> FloatArray:
        """S2S input vector B^H = e^{A_SSP T_SSP} [−1, 0]ᵀ, shape (2,), read-only."""
        return _read_only(-self._ssp_transition[:, 0].copy())


@overload
def lip_flow(p: float, v: float, t: float, lam: float) -> tuple[float, float]: ...
@overload
def lip_flow(
    p: FloatOrArray, v: FloatOrArray, t: FloatOrArray, lam: float
) -> tuple[FloatOrArray, FloatOrArray]: ...
def lip_flow(
    p: FloatOrArray, v: FloatOrArray, t: FloatOrArray, lam: float
) -> tuple[FloatOrArray, FloatOrArray]:
    """Flow the LIP p̈ = λ²p in closed form for a time ``t``.

    p(t) = p cosh(λt) + (v/λ) sinh(λt),   v(t) = pλ sinh(λt) + v cosh(λt).

    Args:
        p: Initial COM position relative to the stance foot [m] (float or array).
        v: Initial COM velocity [m/s] (float or array).
        t: Flow time [s]; negative values flow backward (float or array).
        lam: Pendulum rate λ [1/s].

    Returns:
        ``(p(t), v(t))`` [m, m/s]: floats for scalar inputs, else arrays broadcast over them.
    """
    if isinstance(p, (float, int)) and isinstance(v, (float, int)) and isinstance(t, (float, int)):
        # Scalar fast path: this runs every control tick, and numpy ufuncs on scalars cost µs.
        c = math.cosh(lam * t)
        s = math.sinh(lam * t)
        return p * c + v / lam * s, p * lam * s + v * c
    cosh = np.cosh(np.multiply(lam, t))
    sinh = np.sinh(np.multiply(lam, t))
    return p * cosh + np.divide(v, lam) * sinh, np.multiply(p, lam) * sinh + v * cosh


@overload
def predict_preimpact(p: float, v: float, time_left: float, lam: float) -> tuple[float, float]: ...
@overload
def predict_preimpact(
    p: FloatOrArray, v: FloatOrArray, time_left: FloatOrArray, lam: float
) -> tuple[FloatOrArray, FloatOrArray]: ...
def predict_preimpact(
    p: FloatOrArray, v: FloatOrArray, time_left: FloatOrArray, lam: float
) -> tuple[FloatOrArray, FloatOrArray]:
    """Predict the pre-impact state from the current state and the time left in the SSP.

    Equals :func:`lip_flow` with t = max(time_left, 0): past the nominal end of the step (a
    late touchdown) the current state is the best available pre-impact estimate, and flowing
    backward would invent one.

    Args:
        p: Current COM position relative to the stance foot [m].
        v: Current COM velocity [m/s].
        time_left: Time until the nominal end of the SSP [s].
        lam: Pendulum rate λ [1/s].

    Returns:
        Predicted pre-impact ``(p⁻, v⁻)`` [m, m/s].
    """
    if isinstance(time_left, (float, int)):
        return lip_flow(p, v, max(time_left, 0.0), lam)
    return lip_flow(p, v, np.maximum(time_left, 0.0), lam)


def predict_preimpact_forced(p: float, v: float, accel: float, time_left: float,
                             lam: float) -> tuple[float, float]:
    """The pre-impact state under a constant external acceleration over the rest of the step.

    With a force F on the robot, ẍ = λ² x + a (a = F/M): in the shifted coordinate
    x̃ = x + a/λ² this is the plain LIP, so (p⁻, v⁻) = lip_flow(p + a/λ², v) − (a/λ², 0). A
    push of F resisting the walk is a pivot moved a/λ² = F z₀/(M g) ahead.

    Args:
        p: Current COM position relative to the stance foot [m].
        v: Current COM velocity [m/s].
        accel: External acceleration a [m/s²] (0: :func:`predict_preimpact`).
        time_left: Time until the nominal end of the SSP [s].
        lam: Pendulum rate λ [1/s].

    Returns:
        Predicted pre-impact ``(p⁻, v⁻)`` [m, m/s].
    """
    shift = accel / (lam * lam)
    p_pre, v_pre = lip_flow(p + shift, v, max(time_left, 0.0), lam)
    return p_pre - shift, v_pre


def spectral_radius(M: ArrayLike) -> float:
    """Largest eigenvalue magnitude max|eig(M)| of a square matrix (< 1 ⇔ Schur stable)."""
    matrix = np.asarray(M, dtype=float)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise ValueError(f"spectral_radius needs a square matrix, got shape {matrix.shape}")
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def deadbeat_gain(model: HlipModel) -> FloatArray:
    """Deadbeat stepping gain K = [1, T_DSP + coth(λ T_SSP)/λ].

    With u = u^H + K (x − x^H), both eigenvalues of A + B K are zero, so an error in the
    pre-impact state is removed in two steps.

    Args:
        model: H-LIP parameters.

    Returns:
        Gain K, shape (2,) [1, s].
    """
    lam = model.lam
    return np.array([1.0, model.t_dsp + 1.0 / (lam * math.tanh(lam * model.t_ssp))])


def lqr_gain(model: HlipModel, q: tuple[float, float] = (1.0, 0.5), r: float = 4.0) -> FloatArray:
    """Discrete infinite-horizon LQR stepping gain for the S2S map.

    Minimises Σ x_kᵀ Q x_k + R u_k², Q = diag(q), with P the stabilising solution of the
    discrete algebraic Riccati equation P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q. The sign is
    chosen for the law u = u^H + K (x − x^H) (closed loop A + B K):

        K = −(R + BᵀPB)⁻¹ BᵀPA.

    Args:
        model: H-LIP parameters.
        q: Diagonal state weights (position, velocity), each ≥ 0.
        r: Step weight R > 0.

    Returns:
        Gain K, shape (2,) [1, s].

    Raises:
        ValueError: If a weight is invalid, or the closed loop is not Schur (spectral
            radius ≥ 1).
    """
    q_diag = np.asarray(q, dtype=float)
    if q_diag.shape != (2,) or not np.all(np.isfinite(q_diag)) or np.any(q_diag < 0.0):
        raise ValueError(f"lqr_gain q must be two finite weights >= 0, got {q!r}")
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"lqr_gain r must be finite and > 0, got {r!r}")
    a = model.A
    b = model.B.reshape(2, 1)
    p = scipy.linalg.solve_discrete_are(a, b, np.diag(q_diag), np.array([[r]]))
    gain = -np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()
    rho = spectral_radius(a + b @ gain.reshape(1, 2))
    if rho >= 1.0:
        raise ValueError(f"LQR closed loop A + B K is not Schur: spectral radius {rho:.6g} >= 1")
    return gain


def p1_orbit(model: HlipModel, velocity: float) -> tuple[FloatArray, float]:
    """Period-1 orbit (every step identical) for a desired average velocity.

    u* = v T with T = T_SSP + T_DSP (the COM advances one step length per step), and the fixed
    point of x = A x + B u*:  x* = (I − A)⁻¹ B u*. (I − A) is always invertible: det A = 1 and
    tr A > 2, so A's eigenvalues are real, positive and 1/μ, μ ≠ 1.

    Args:
        model: H-LIP parameters.
        velocity: Desired average COM velocity in this plane [m/s].

    Returns:
        ``(x*, u*)``: pre-impact state [m, m/s], shape (2,), and step length [m].
    """
    u_star = velocity * model.step_period
    x_star = np.linalg.solve(np.eye(2) - model.A, model.B * u_star)
    return cast(FloatArray, x_star), u_star


def p2_orbit(
    model: HlipModel, velocity: float, width: float
) -> tuple[FloatArray, FloatArray, float, float]:
    """Period-2 orbit (alternating steps) for the frontal plane.

    Steps alternate u_a = v T + width (the left, +y, foot swings and lands left of the right
    stance foot) and u_b = v T − width (the right foot swings). ``x_a`` is the pre-impact state
    that precedes step u_a (end of a right-foot stance), ``x_b`` the one preceding u_b:

        x_b = A x_a + B u_a,   x_a = A x_b + B u_b
        ⇒ x_a = (I − A²)⁻¹ (A B u_a + B u_b),   x_b = (I − A²)⁻¹ (A B u_b + B u_a).

    Args:
        model: H-LIP parameters.
        velocity: Desired average lateral COM velocity [m/s].
        width: Step-width offset [m]; for stepping in place the feet are ``width`` apart at
            each touchdown. Positive for a normal (non-crossing) gait.

    Returns:
        ``(x_a, x_b, u_a, u_b)``: pre-impact states [m, m/s], shape (2,) each, and steps [m].
    """
    nominal = velocity * model.step_period
    u_a = nominal + width
    u_b = nominal - width
    a, b = model.A, model.B
    lhs = np.eye(2) - a @ a
    x_a = np.linalg.solve(lhs, a @ b * u_a + b * u_b)
    x_b = np.linalg.solve(lhs, a @ b * u_b + b * u_a)
    return cast(FloatArray, x_a), cast(FloatArray, x_b), u_a, u_b


def mid_stance_offset(model: HlipModel, width: float) -> float:
    """Lateral COM offset from the stance foot at mid single support on the in-place P2 orbit.

    Taken in the left-foot stance (the phase that ends in ``x_b`` of :func:`p2_orbit`, before
    the right foot's step), where the COM lies to the right of the stance foot: the value is
    negative for a positive width. In the right-foot stance the offset is its negative (the
    orbit at zero velocity is mirror-symmetric). Computed by flowing x_b back T_SSP/2; in closed
    form p_mid = −width / ((2 + T_DSP σ) cosh(λ T_SSP/2)) with σ = λ tanh(λ T_SSP/2), which is
    −(W/2)/cosh(λ T_SSP/2) for T_DSP = 0 (``docs/design.md`` §5.5).

    Args:
        model: H-LIP parameters.
        width: Step width W [m] as in :func:`p2_orbit`.

    Returns:
        Mid-stance lateral COM position relative to the left stance foot [m].
    """
    _, x_b, _, _ = p2_orbit(model, 0.0, width)
    p_mid, _ = lip_flow(x_b[0], x_b[1], -0.5 * model.t_ssp, model.lam)
    return float(p_mid)


class StepPlanner:
    """H-LIP stepping law for one plane: u = u_nominal + K (x_pre − x_target).

    Deliberately trivial so that a disturbance observer can wrap :meth:`step` later.

    Args:
        model: H-LIP parameters of the gait.
        gain: Stepping gain K, shape (2,) [1, s], e.g. from :func:`lqr_gain`.
    """

    predict_preimpact = staticmethod(predict_preimpact)

    def __init__(self, model: HlipModel, gain: ArrayLike) -> None:
        k = np.array(gain, dtype=float)
        if k.shape != (2,) or not np.all(np.isfinite(k)):
            raise ValueError(f"StepPlanner gain must be 2 finite numbers, got {gain!r}")
        self.model = model
        self.gain = _read_only(k)
        self._k = (float(k[0]), float(k[1]))  # scalar math: this runs every control tick

    def step(self, x_pre_pred: Coordinates, x_target_pre: Coordinates, u_nominal: float) -> float:
        """Step length for the current swing.

        Args:
            x_pre_pred: Predicted pre-impact state ``[p, v]`` of the robot [m, m/s].
            x_target_pre: Pre-impact state of the target orbit [m, m/s].
            u_nominal: Orbit step u^H [m].

        Returns:
            Step u = u_nominal + K (x_pre_pred − x_target_pre) [m].
        """
        k0, k1 = self._k
        return float(
            u_nominal
            + k0 * (x_pre_pred[0] - x_target_pre[0])
            + k1 * (x_pre_pred[1] - x_target_pre[1])
        )
