"""Mass of an unknown box from the interaction force of the foot that pushes it.

Model (paper section 3.1, ``docs/design.md`` §4.6). A box of unknown mass ``m`` slides on a
horizontal floor with a known Coulomb coefficient ``μ``. The foot exerts the force
``f = (f_x, f_y, f_z)`` ON THE BOX, in the world frame with ``z`` up. The floor carries the
weight and the vertical part of the push, ``N = m g − f_z``, so pressing down (``f_z < 0``)
adds friction and lifting (``f_z > 0``) removes it. While the box slides with horizontal
velocity ``v`` (``|v| > v_min``) and acceleration ``a``, with ``v̂ = v / |v|``::

    m a = f_xy − μ (m g − f_z) v̂   ⇔   f_xy + μ f_z v̂ = m (a + μ g v̂),

which is linear in the mass: ``y = m φ`` with the 2-vectors ``y = f_xy + μ f_z v̂`` [N] and
``φ = a + μ g v̂`` [m/s²]. A box that stays still under the force is held by static friction,
``|f_xy| ≤ μ (m g − f_z)``, which bounds the mass from below:
``m ≥ (|f_xy| + μ f_z) / (μ g)``.

Estimators (each returns a :class:`MassEstimate` carrying its sample count and uncertainty):

* :func:`paper_estimate`: the paper's per-sample least squares ``m_i = φ_iᵀ y_i / φ_iᵀ φ_i``
  with ``m_i ≥ 0``, averaged. Faithful, but dominated by samples with small ``|φ|`` and by
  noise in the acceleration.
* :func:`batch_estimate`: one least-squares fit over the window,
  ``m = Σ φ_iᵀ y_i / Σ φ_iᵀ φ_i``. Noise in ``a`` enters ``Σ φᵀφ`` squared and biases ``m``
  low, so force and velocity (and acceleration) must be smoothed ALIKE before the fit
  (``docs/design.md`` §3); :func:`~safewalk.estimation.samples.smooth` does that, and the
  caller decides whether to use it.
* :func:`impulse_momentum_estimate`: the model integrated over the sliding window needs no
  acceleration at all, only velocity differences; the most robust to the chattering box.
* :func:`static_lower_bound`: the bound above for a box that did not move.

:data:`ESTIMATORS` is the one list of the estimators, by name, each in the form that reads a
:class:`~safewalk.estimation.samples.ContactWindow`; :func:`estimate_from_samples` runs one of
them, and the online estimation, the Fig. 5 analysis and the benchmarks iterate over it. To add
an estimator, write it here and add its window form to :data:`ESTIMATORS`.

Degenerate input (no samples, no force, a box that never slid, a vanishing regressor) gives
an estimate with ``mass_kg=None`` ("unknown"), never a division by zero or a NaN. NaN or
infinite input raises :class:`ValueError` naming the argument.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.estimation.samples import (
    ContactWindow,
    check_quantile,
    finite_array,
    finite_scalar,
    force_samples,
    horizontal_samples,
)
from safewalk.geometry import GRAVITY

__all__ = [
    "BEST_ESTIMATOR",
    "ESTIMATORS",
    "MassEstimate",
    "WindowEstimator",
    "batch_estimate",
    "estimate_from_samples",
    "impulse_momentum_estimate",
    "paper_estimate",
    "static_lower_bound",
]

# Smallest φᵀφ [(m/s²)²] a per-sample fit divides by: below it the sample carries no
# information about m (the friction term cancels the acceleration) and only amplifies noise.
_PHI_SQ_MIN = 1e-9
# Smallest denominator [m/s] of the impulse-momentum ratio, same reason.
_IMPULSE_DEN_MIN = 1e-9
# A recording gap: an interval longer than this multiple of the median interval is not
# integrated over, because the force acting during the gap was not recorded.
_GAP_FACTOR = 1.5


@dataclass(frozen=True)
class MassEstimate:
    """An estimate of a box's mass.

    Attributes:
        mass_kg: Estimated mass [kg], ``None`` when the data does not determine it.
        std_kg: Standard uncertainty of ``mass_kg`` [kg], ``None`` when it cannot be computed
            (unknown mass, or too few samples).
        n_samples: Number of samples the estimate used.
        lower_bound_kg: Lower bound on the mass [kg] from static samples, ``None`` if none.
        method: Name of the estimator, a key of :data:`ESTIMATORS`.
    """

    mass_kg: float | None
    std_kg: float | None
    n_samples: int
    lower_bound_kg: float | None
    method: str

    def __post_init__(self) -> None:
        for name in ("mass_kg", "std_kg", "lower_bound_kg"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite non-negative number or None")
        if self.n_samples < 0:
            raise ValueError("n_samples must be non-negative")

    @property
    def known(self) -> bool:
        """Whether the mass was determined (``mass_kg`` is not ``None``)."""
        return self.mass_kg is not None

    @classmethod
    def unknown(
        cls, method: str, n_samples: int = 0, lower_bound_kg: float | None = None
    ) -> MassEstimate:
        """The "unknown" estimate of ``method`` after ``n_samples`` usable samples."""
        return cls(None, None, n_samples, lower_bound_kg, method)



# --------------------------------------------------------------------------- model pieces


def _unit_velocity(v: NDArray[np.float64], v_min: float) -> tuple[NDArray, NDArray]:
    """Sliding mask ``|v| > v_min`` and ``v̂`` (zero where not sliding)."""
    speed = np.linalg.norm(v, axis=1)
    sliding = speed > v_min
    vhat = np.zeros_like(v)
    vhat[sliding] = v[sliding] / speed[sliding, None]
    return sliding, vhat


def _force_mask(f: NDArray[np.float64], f_min: float) -> NDArray[np.bool_]:
    return np.linalg.norm(f, axis=1) > f_min


def _drop_peaks(
    f: NDArray[np.float64], mask: NDArray[np.bool_], peak_quantile: float | None
) -> NDArray[np.bool_]:
    """Remove impact peaks: samples whose ``|f|`` exceeds the quantile over ``mask``.

    The quantile is taken over the samples still eligible (sliding, non-zero force), not over
    the whole window, so that samples without contact do not pull the threshold down.
    """
    if peak_quantile is None or not mask.any():
        return mask
    norm = np.linalg.norm(f, axis=1)
    return mask & (norm <= np.quantile(norm[mask], peak_quantile))


def _regression(
    f: NDArray[np.float64], vhat: NDArray[np.float64], a: NDArray[np.float64], mu: float, g: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``y = f_xy + μ f_z v̂`` [N] and ``φ = a + μ g v̂`` [m/s²], both (N, 2)."""
    y = f[:, :2] + mu * f[:, 2:3] * vhat
    phi = a + mu * g * vhat
    return y, phi



# --------------------------------------------------------------------------- estimators


def paper_estimate(
    f: ArrayLike,
    v: ArrayLike,
    a: ArrayLike,
    mu: float,
    g: float = GRAVITY,
    n_est: int | None = None,
    v_min: float = 0.02,
    peak_quantile: float | None = 0.95,
    *,
    f_min: float = 1e-6,
) -> MassEstimate:
    """The paper's estimator: per-sample least squares with ``m ≥ 0``, then the mean.

    For each usable sample ``i`` the one-parameter fit of ``y_i = m φ_i`` (paper eq. for
    ``m*(i)``) is ``m_i = max(0, φ_iᵀ y_i / φ_iᵀ φ_i)``; the estimate is the mean of the first
    ``n_est`` of them, its uncertainty the standard error ``s / √n`` (``s`` the sample
    standard deviation of the ``m_i``). Usable samples slide (``|v| > v_min``), carry a
    non-zero force (``|f| > f_min``, the paper's "non-zero data"), have ``φᵀφ`` above a tiny
    floor, and are not impact peaks: samples whose ``|f|`` is above the ``peak_quantile`` of
    ``|f|`` over the sliding, forced samples of the window are discarded. Samples clipped to
    ``m_i = 0`` stay in the mean (they are the constrained solutions).

    Args:
        f: Force on the box, world frame [N], shape (N, 3).
        v: Box velocity [m/s], shape (N, 2) or (N, 3) (only x, y are used).
        a: Box acceleration [m/s²], same shape rule as ``v``.
        mu: Box-floor Coulomb coefficient (>= 0).
        g: Gravitational acceleration [m/s²] (> 0).
        n_est: Number of usable samples to average, in time order; all if ``None``.
        v_min: Speed above which the box counts as sliding [m/s].
        peak_quantile: Quantile in (0, 1] above which ``|f|`` is an impact peak; ``None``
            keeps every sample.
        f_min: Force magnitude above which a sample counts as non-zero [N].

    Returns:
        The estimate (method ``"paper"``); unknown when no sample is usable.

    Raises:
        ValueError: On NaN input, inconsistent shapes or invalid parameters.
    """
    f_arr = force_samples(f)
    n = f_arr.shape[0]
    v_arr = horizontal_samples(v, "v", n)
    a_arr = horizontal_samples(a, "a", n)
    mu = finite_scalar(mu, "mu")
    g = finite_scalar(g, "g", strict=True)
    v_min = finite_scalar(v_min, "v_min")
    f_min = finite_scalar(f_min, "f_min")
    check_quantile(peak_quantile, "peak_quantile")
    if n_est is not None and n_est < 1:
        raise ValueError(f"n_est must be >= 1 or None, got {n_est}")

    sliding, vhat = _unit_velocity(v_arr, v_min)
    y, phi = _regression(f_arr, vhat, a_arr, mu, g)
    phi_sq = np.einsum("ij,ij->i", phi, phi)
    mask = _drop_peaks(f_arr, sliding & _force_mask(f_arr, f_min), peak_quantile)
    idx = np.flatnonzero(mask & (phi_sq > _PHI_SQ_MIN))[:n_est]
    if idx.size == 0:
        return MassEstimate.unknown("paper")
    m_i = np.maximum(0.0, np.einsum("ij,ij->i", phi[idx], y[idx]) / phi_sq[idx])
    std = float(np.std(m_i, ddof=1) / math.sqrt(idx.size)) if idx.size > 1 else None
    return MassEstimate(float(np.mean(m_i)), std, int(idx.size), None, "paper")


def batch_estimate(
    f: ArrayLike,
    v: ArrayLike,
    a: ArrayLike,
    mu: float,
    g: float = GRAVITY,
    v_min: float = 0.02,
    *,
    f_min: float = 1e-6,
    peak_quantile: float | None = None,
) -> MassEstimate:
    """Batch least squares of ``y_i = m φ_i`` over the whole sliding window.

    Minimising ``Σ_i ‖y_i − m φ_i‖²`` over the usable samples gives
    ``m = max(0, Σ φ_iᵀ y_i / Σ φ_iᵀ φ_i)``: samples weigh by ``|φ_i|²``, so the small-``φ``
    samples that dominate the per-sample average do not matter here. The uncertainty is the
    least-squares one, ``σ_m² = σ̂² / Σ φᵀφ`` with ``σ̂² = Σ ‖y_i − m φ_i‖² / (2n − 1)``
    (``2n`` scalar equations, one parameter); it reflects scatter, not the bias below.

    Noise in the acceleration inflates ``Σ φᵀφ`` and biases ``m`` low (errors in variables);
    ``f``, ``v`` and ``a`` must be smoothed alike (``docs/design.md`` §3; see
    :func:`~safewalk.estimation.samples.smooth`) before calling this. The signals are used as
    given.

    Args:
        f: Force on the box, world frame [N], shape (N, 3).
        v: Box velocity [m/s], shape (N, 2) or (N, 3) (only x, y are used).
        a: Box acceleration [m/s²], same shape rule as ``v``.
        mu: Box-floor Coulomb coefficient (>= 0).
        g: Gravitational acceleration [m/s²] (> 0).
        v_min: Speed above which the box counts as sliding [m/s].
        f_min: Force magnitude above which a sample counts as non-zero [N]; samples of a
            coasting box carry no information about the mass and only add noise.
        peak_quantile: Optional impact-peak rejection as in :func:`paper_estimate`.

    Returns:
        The estimate (method ``"batch"``); unknown when no sample is usable or
        ``Σ φᵀφ`` vanishes.

    Raises:
        ValueError: On NaN input, inconsistent shapes or invalid parameters.
    """
    f_arr = force_samples(f)
    n = f_arr.shape[0]
    v_arr = horizontal_samples(v, "v", n)
    a_arr = horizontal_samples(a, "a", n)
    mu = finite_scalar(mu, "mu")
    g = finite_scalar(g, "g", strict=True)
    v_min = finite_scalar(v_min, "v_min")
    f_min = finite_scalar(f_min, "f_min")
    check_quantile(peak_quantile, "peak_quantile")

    sliding, vhat = _unit_velocity(v_arr, v_min)
    mask = _drop_peaks(f_arr, sliding & _force_mask(f_arr, f_min), peak_quantile)
    count = int(mask.sum())
    if count == 0:
        return MassEstimate.unknown("batch")
    y, phi = _regression(f_arr[mask], vhat[mask], a_arr[mask], mu, g)
    s_phiphi = float(np.sum(phi * phi))
    if s_phiphi <= count * _PHI_SQ_MIN:
        return MassEstimate.unknown("batch", count)
    m = max(0.0, float(np.sum(phi * y)) / s_phiphi)
    dof = 2 * count - 1
    sigma_sq = float(np.sum((y - m * phi) ** 2)) / dof
    return MassEstimate(m, math.sqrt(sigma_sq / s_phiphi), count, None, "batch")


def _intervals(dt: float | ArrayLike, n: int) -> NDArray[np.float64]:
    """(n − 1,) interval lengths from a scalar period or an array of intervals."""
    dt_arr = finite_array(dt, "dt")
    if dt_arr.ndim == 0:
        intervals = np.full(max(n - 1, 0), float(dt_arr))
    elif dt_arr.shape == (max(n - 1, 0),):
        intervals = dt_arr
    else:
        raise ValueError(f"dt must be a scalar or have shape ({max(n - 1, 0)},)")
    if np.any(intervals <= 0.0):
        raise ValueError("dt must be positive")
    return intervals


def impulse_momentum_estimate(
    f: ArrayLike,
    v: ArrayLike,
    dt: float | ArrayLike,
    mu: float,
    g: float = GRAVITY,
    v_min: float = 0.02,
    *,
    f_min: float = 1e-6,
    n_blocks: int = 8,
) -> MassEstimate:
    """Impulse-momentum estimate: the sliding law integrated over the sliding window.

    Integrating ``f_xy + μ f_z v̂ = m (a + μ g v̂)`` over an interval of sliding and
    projecting on the mean sliding direction ``û`` (the normalised sum of ``v̂``) gives::

        m = Σ ∫ (f_xy + μ f_z v̂)·û dt  /  Σ (Δv·û + μ g ∫ v̂·û dt),

    where the sums run over the intervals between consecutive samples that both slide and
    carry force, the integrals use the trapezoidal rule and ``Δv`` is the velocity change over
    the interval, so no acceleration is needed and the noisy instantaneous acceleration of a
    chattering box averages out. Intervals longer than 1.5× the median interval are recording
    gaps (the force during the gap is unknown) and are skipped, so several contacts can be
    concatenated.

    Uncertainty: delete-one-block jackknife. The usable intervals are split, in time order,
    into ``K = min(n_blocks, #intervals)`` contiguous blocks; with ``m_(k)`` the ratio of the
    sums without block ``k``, ``σ_m² = (K − 1)/K Σ_k (m_(k) − mean m_(k))²``. Blocks keep the
    correlation between neighbouring samples that a per-sample jackknife would ignore.

    Args:
        f: Force on the box, world frame [N], shape (N, 3).
        v: Box velocity [m/s], shape (N, 2) or (N, 3) (only x, y are used).
        dt: Sample period [s] (uniform sampling), or the (N − 1,) intervals between samples.
        mu: Box-floor Coulomb coefficient (>= 0).
        g: Gravitational acceleration [m/s²] (> 0).
        v_min: Speed above which the box counts as sliding [m/s].
        f_min: Force magnitude above which a sample counts as non-zero [N].
        n_blocks: Number of jackknife blocks (>= 2).

    Returns:
        The estimate (method ``"impulse"``, ``n_samples`` the samples in usable intervals);
        unknown when no interval is usable, the sliding directions cancel, the denominator
        vanishes or the impulse balance is not positive.

    Raises:
        ValueError: On NaN input, inconsistent shapes or invalid parameters.
    """
    f_arr = force_samples(f)
    n = f_arr.shape[0]
    v_arr = horizontal_samples(v, "v", n)
    intervals = _intervals(dt, n)
    mu = finite_scalar(mu, "mu")
    g = finite_scalar(g, "g", strict=True)
    v_min = finite_scalar(v_min, "v_min")
    f_min = finite_scalar(f_min, "f_min")
    if n_blocks < 2:
        raise ValueError(f"n_blocks must be >= 2, got {n_blocks}")

    sliding, vhat = _unit_velocity(v_arr, v_min)
    mask = sliding & _force_mask(f_arr, f_min)
    no_gap = intervals <= _GAP_FACTOR * np.median(intervals) if n > 1 else intervals > 0
    valid = mask[:-1] & mask[1:] & no_gap
    if not valid.any():
        return MassEstimate.unknown("impulse")
    used = np.zeros(n, dtype=bool)
    used[:-1] |= valid
    used[1:] |= valid
    count = int(used.sum())
    direction = vhat[used].sum(axis=0)
    norm = float(np.linalg.norm(direction))
    if norm <= 1e-9 * count:
        return MassEstimate.unknown("impulse", count)
    u = direction / norm

    y_u = (f_arr[:, :2] + mu * f_arr[:, 2:3] * vhat) @ u
    h_u = vhat @ u
    k = np.flatnonzero(valid)
    h = intervals[k]
    # Per-interval contributions; their sums over any set of intervals obey num = m · den.
    num = 0.5 * h * (y_u[k] + y_u[k + 1])
    den = (v_arr[k + 1] - v_arr[k]) @ u + mu * g * 0.5 * h * (h_u[k] + h_u[k + 1])
    num_total, den_total = float(num.sum()), float(den.sum())
    if den_total <= _IMPULSE_DEN_MIN or num_total <= 0.0:
        # A non-positive impulse balance is no mass (it was clipped to 0 kg once, and a 23 kg
        # box estimated at 0 kg was ranked below the lighter one and pushed).
        return MassEstimate.unknown("impulse", count)
    m = num_total / den_total

    blocks = np.array_split(np.arange(k.size), min(n_blocks, k.size))
    std: float | None = None
    if len(blocks) >= 2:
        num_out = np.array([num_total - num[b].sum() for b in blocks])
        den_out = np.array([den_total - den[b].sum() for b in blocks])
        if np.all(den_out > _IMPULSE_DEN_MIN):
            m_out = np.maximum(0.0, num_out / den_out)
            n_b = len(blocks)
            std = math.sqrt((n_b - 1) / n_b * float(np.sum((m_out - m_out.mean()) ** 2)))
    return MassEstimate(m, std, count, None, "impulse")


def static_lower_bound(
    f: ArrayLike,
    v: ArrayLike,
    mu: float,
    g: float = GRAVITY,
    v_still: float = 0.005,
    *,
    f_min: float = 1e-6,
    quantile: float = 1.0,
) -> float | None:
    """Lower bound on the mass of a box that static friction held in place.

    A box at rest (``|v| ≤ v_still``) under the force ``f`` is held by static friction,
    ``|f_xy| ≤ μ (m g − f_z)``, so every such sample gives
    ``m ≥ b_i = (|f_xy| + μ f_z) / (μ g)`` and the bound is the largest ``b_i`` (pressing down,
    ``f_z < 0``, lowers it: the friction it adds is not the box's weight). With noisy forces
    a ``quantile`` below 1 (e.g. 0.95) keeps single noise spikes from overshooting the mass.

    Args:
        f: Force on the box, world frame [N], shape (N, 3).
        v: Box velocity [m/s], shape (N, 2) or (N, 3) (only x, y are used).
        mu: Box-floor Coulomb coefficient (>= 0).
        g: Gravitational acceleration [m/s²] (> 0).
        v_still: Speed at or below which the box counts as still [m/s].
        f_min: Force magnitude above which a sample counts as non-zero [N].
        quantile: Quantile of the per-sample bounds to report, in (0, 1].

    Returns:
        The bound [kg], at least 0; ``None`` without a still sample under non-zero force, or
        for ``mu == 0`` (a frictionless floor cannot hold a pushed box, so no bound follows).

    Raises:
        ValueError: On NaN input, inconsistent shapes or invalid parameters.
    """
    f_arr = force_samples(f)
    v_arr = horizontal_samples(v, "v", f_arr.shape[0])
    mu = finite_scalar(mu, "mu")
    g = finite_scalar(g, "g", strict=True)
    v_still = finite_scalar(v_still, "v_still")
    f_min = finite_scalar(f_min, "f_min")
    check_quantile(quantile, "quantile")
    mask = (np.linalg.norm(v_arr, axis=1) <= v_still) & _force_mask(f_arr, f_min)
    if mu == 0.0 or not mask.any():
        return None
    bounds = (np.linalg.norm(f_arr[mask, :2], axis=1) + mu * f_arr[mask, 2]) / (mu * g)
    return max(0.0, float(np.quantile(bounds, quantile)))



# --------------------------------------------------------------------------- registry


class WindowEstimator(Protocol):
    """An estimator in the form :data:`ESTIMATORS` holds: a mass from one contact window."""

    def __call__(
        self, window: ContactWindow, mu: float, g: float, v_min: float, f_min: float
    ) -> MassEstimate:
        """Estimate the mass of the box the window's samples were recorded on.

        Args:
            window: The samples, at least one, already smoothed if they are to be.
            mu: Box-floor Coulomb coefficient (>= 0).
            g: Gravitational acceleration [m/s²] (> 0).
            v_min: Speed above which the box counts as sliding [m/s].
            f_min: Force magnitude above which a sample counts as non-zero [N].

        Returns:
            The estimate, its ``method`` the estimator's name.
        """


def _paper_on_window(
    window: ContactWindow, mu: float, g: float, v_min: float, f_min: float
) -> MassEstimate:
    """:func:`paper_estimate` on the window's acceleration (measured or dv/dt)."""
    a = window.acceleration()
    if a is None:
        return MassEstimate.unknown("paper")
    return paper_estimate(window.f, window.v, a, mu, g, v_min=v_min, f_min=f_min)


def _batch_on_window(
    window: ContactWindow, mu: float, g: float, v_min: float, f_min: float
) -> MassEstimate:
    """:func:`batch_estimate` on the window's acceleration (measured or dv/dt)."""
    a = window.acceleration()
    if a is None:
        return MassEstimate.unknown("batch")
    return batch_estimate(window.f, window.v, a, mu, g, v_min, f_min=f_min)


def _impulse_on_window(
    window: ContactWindow, mu: float, g: float, v_min: float, f_min: float
) -> MassEstimate:
    """:func:`impulse_momentum_estimate` over the actual sample intervals (gaps skipped)."""
    # A single sample has no interval; any positive period then finds nothing to integrate.
    intervals = np.diff(window.t) if len(window) > 1 else 1.0
    return impulse_momentum_estimate(window.f, window.v, intervals, mu, g, v_min, f_min=f_min)


ESTIMATORS: Mapping[str, WindowEstimator] = MappingProxyType({
    "paper": _paper_on_window,
    "batch": _batch_on_window,
    "impulse": _impulse_on_window,
})
"""Estimator name → its window form, in the order the results report them."""

BEST_ESTIMATOR = "impulse"
"""The estimator whose masses rank the boxes: the most accurate over the probing sweeps
(``benchmarks/estimation_sweep.py``, seeds 0 / 1: median |relative error| 5.3 / 4.8 % against
6.5 / 7.4 % for batch and 16.1 / 21.2 % for paper), and it needs no acceleration."""


def estimate_from_samples(
    window: ContactWindow,
    mu: float,
    method: str = "batch",
    *,
    g: float = GRAVITY,
    cutoff_hz: float | None = None,
    v_min: float = 0.02,
    v_still: float = 0.005,
    f_min: float = 1e-6,
) -> MassEstimate:
    """Estimate a box's mass from a contact window with the chosen estimator.

    When ``cutoff_hz`` is given, force, velocity and acceleration are smoothed alike
    (:meth:`ContactWindow.smoothed`). Without a measured acceleration, ``a`` is the derivative
    of ``v`` (:meth:`ContactWindow.acceleration`). The impulse estimator integrates over the
    actual sample intervals, skipping recording gaps. The result's ``lower_bound_kg`` is
    :func:`static_lower_bound` of the window's still samples.

    Args:
        window: The samples.
        mu: Box-floor Coulomb coefficient (>= 0).
        method: A key of :data:`ESTIMATORS`.
        g: Gravitational acceleration [m/s²].
        cutoff_hz: Smoothing cutoff [Hz]; ``None`` uses the signals as recorded.
        v_min: Speed above which the box counts as sliding [m/s].
        v_still: Speed at or below which the box counts as still [m/s].
        f_min: Force magnitude above which a sample counts as non-zero [N].

    Returns:
        The estimate, unknown when the window does not determine the mass.

    Raises:
        ValueError: On an unknown ``method`` or invalid parameters.
    """
    if method not in ESTIMATORS:
        raise ValueError(f"method must be one of {', '.join(repr(m) for m in ESTIMATORS)}, "
                         f"got {method!r}")
    if len(window) == 0:
        return MassEstimate.unknown(method)
    if cutoff_hz is not None:
        window = window.smoothed(cutoff_hz)
    bound = static_lower_bound(window.f, window.v, mu, g, v_still, f_min=f_min)
    est = ESTIMATORS[method](window, mu, g, v_min, f_min)
    return dataclasses.replace(est, lower_bound_kg=bound)
