"""Contact samples: the signals recorded while the foot pushes a box, checked and smoothed.

A :class:`ContactWindow` holds one box's samples (time, force on the box, box velocity and
acceleration); the mass estimators of :mod:`safewalk.estimation.mass` read it. The validators
here are shared by the window and the estimators, so that a NaN or a wrongly shaped argument is
reported the same way, naming the argument, wherever it enters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

__all__ = [
    "ContactWindow",
    "check_quantile",
    "finite_array",
    "finite_scalar",
    "force_samples",
    "horizontal_samples",
    "smooth",
]

# --------------------------------------------------------------------------- validation


def finite_array(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float array; ValueError naming ``name`` if any entry is NaN or infinite."""
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def finite_scalar(x: float, name: str, *, minimum: float = 0.0, strict: bool = False) -> float:
    """``x`` as a float; ValueError naming ``name`` unless finite and ≥ (``strict``: >) minimum."""
    value = float(x)
    bad = value <= minimum if strict else value < minimum
    if not math.isfinite(value) or bad:
        relation = ">" if strict else ">="
        raise ValueError(f"{name} must be finite and {relation} {minimum}, got {x!r}")
    return value


def horizontal_samples(x: ArrayLike, name: str, n: int) -> NDArray[np.float64]:
    """An (n, 2) array of horizontal components from an (n, 2) or (n, 3) input."""
    arr = finite_array(x, name)
    if n == 0 and arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape ({n}, 2) or ({n}, 3), got {arr.shape}")
    return arr[:, :2]


def force_samples(f: ArrayLike) -> NDArray[np.float64]:
    """Force samples ``f`` [N] as a finite (N, 3) array ((0, 3) for no samples)."""
    arr = finite_array(f, "f")
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"f must have shape (N, 3), got {arr.shape}")
    return arr


def check_quantile(q: float | None, name: str) -> None:
    """ValueError naming ``name`` unless ``q`` is None or a quantile in (0, 1]."""
    if q is not None and not (0.0 < q <= 1.0):
        raise ValueError(f"{name} must be in (0, 1] or None, got {q!r}")


# --------------------------------------------------------------------------- smoothing


def _end_value(x: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """Value at sample 0 of the least-squares line through the first ``k`` samples."""
    s = np.arange(k, dtype=float)
    s_c = s - s.mean()
    head = x[:k].reshape(k, -1)
    mean = head.mean(axis=0)
    slope = s_c @ (head - mean) / float(s_c @ s_c)
    return (mean - slope * s.mean()).reshape(x.shape[1:])


def smooth(x: ArrayLike, dt: float, cutoff_hz: float, order: int = 2) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass along the first axis (time).

    Runs a Butterworth filter of ``order`` forward and backward (``scipy.signal.sosfiltfilt``,
    the second-order-section form of ``filtfilt``, which stays well conditioned at the small
    normalised cutoffs used here, e.g. 5 Hz at 2 kHz). The magnitude response is
    ``1 / (1 + (f / f_c)^(2·order))`` with zero phase, so it is for offline windows only.
    Smooth the force, velocity and acceleration with the SAME call parameters: the fit relates
    them sample by sample, and a filter applied to one side only shifts or attenuates it
    relative to the other.

    Edges: the filter needs the signal beyond the window. The window is first detrended by
    the straight line joining its two end values, each the end point of a least-squares line
    through the first (last) quarter cutoff period, then padded with one cutoff period of
    zeros on each side, filtered, and the line added back. Straight lines pass exactly
    (a zero-phase filter with unit DC gain preserves them) and, unlike ``filtfilt``'s default
    odd reflection about the single end sample, the padding does not inherit that sample's
    noise: reflecting about a raw sample of a box's acceleration (σ ≈ 10 m/s²) shifted the
    whole padding, and the noisy batch fits of the tests came out 11–56 % low instead of
    3–10 %. Windows shorter than a cutoff period are still distorted at the edges (the filter
    cannot know their continuation); a window not
    longer than ``3 (2 n_sections + 1)`` samples (scipy's minimum pad) is returned unchanged.

    Args:
        x: Samples, shape (N,) or (N, k).
        dt: Sample period [s], > 0.
        cutoff_hz: Cutoff frequency [Hz], in (0, 1 / (2 dt)).
        order: Filter order (>= 1); the zero-phase result has twice that order.

    Returns:
        The smoothed samples, same shape as ``x`` (a copy).

    Raises:
        ValueError: On NaN input or invalid ``dt``, ``cutoff_hz`` or ``order``.
    """
    arr = finite_array(x, "x")
    dt = finite_scalar(dt, "dt", strict=True)
    nyquist = 0.5 / dt
    cutoff = finite_scalar(cutoff_hz, "cutoff_hz", strict=True)
    if cutoff >= nyquist:
        raise ValueError(f"cutoff_hz must be below the Nyquist frequency {nyquist} Hz")
    if order < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    sos = butter(order, cutoff / nyquist, output="sos")
    n = arr.shape[0] if arr.ndim else 0
    if n <= 3 * (2 * sos.shape[0] + 1):
        return arr.copy()
    period = 1.0 / (cutoff * dt)  # samples per cutoff period
    k = min(n, max(2, math.ceil(0.25 * period)))
    start, end = _end_value(arr, k), _end_value(arr[::-1], k)
    ramp_shape = (n,) + (1,) * (arr.ndim - 1)
    ramp = start + (end - start) * np.linspace(0.0, 1.0, n).reshape(ramp_shape)
    pad = np.zeros((math.ceil(period), *arr.shape[1:]))
    padded = np.concatenate([pad, arr - ramp, pad], axis=0)
    out = sosfiltfilt(sos, padded, axis=0, padtype=None)[pad.shape[0] : pad.shape[0] + n]
    return np.asarray(out + ramp, dtype=float)


# --------------------------------------------------------------------------- windows


@dataclass(frozen=True, eq=False)
class ContactWindow:
    """Samples recorded while the foot touched one box.

    Attributes:
        t: Sample times [s], shape (N,), strictly increasing.
        f: Estimated force on the box, world frame [N], shape (N, 3).
        v: Box horizontal velocity [m/s], shape (N, 2) ((N, 3) input keeps x, y).
        a: Box horizontal acceleration [m/s²], shape (N, 2), or ``None`` when not measured
            (the estimators then differentiate ``v``).
    """

    t: NDArray[np.float64]
    f: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        t = finite_array(self.t, "t")
        if t.ndim != 1:
            raise ValueError(f"t must have shape (N,), got {t.shape}")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("t must be strictly increasing")
        f = force_samples(self.f)
        if f.shape[0] != t.size:
            raise ValueError(f"f must have shape ({t.size}, 3), got {f.shape}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "v", horizontal_samples(self.v, "v", t.size))
        if self.a is not None:
            object.__setattr__(self, "a", horizontal_samples(self.a, "a", t.size))

    def __len__(self) -> int:
        return int(self.t.size)

    def smoothed(self, cutoff_hz: float) -> ContactWindow:
        """The window with force, velocity and (if measured) acceleration smoothed alike.

        Each signal goes through :func:`smooth` at ``cutoff_hz`` [Hz] with the median sample
        interval as its period; the times are kept. A window of fewer than two samples has no
        interval and is returned as it is.
        """
        if len(self) < 2:
            return self
        dt = float(np.median(np.diff(self.t)))
        f, v = smooth(self.f, dt, cutoff_hz), smooth(self.v, dt, cutoff_hz)
        a = None if self.a is None else smooth(self.a, dt, cutoff_hz)
        return ContactWindow(self.t, f, v, a)

    def acceleration(self) -> NDArray[np.float64] | None:
        """The box's horizontal acceleration [m/s²], shape (N, 2).

        As measured when it was; otherwise dv/dt by second-order central differences on the
        sample times (one-sided at the ends, ``np.gradient``), and ``None`` for a single
        sample, which has no derivative.
        """
        if self.a is not None:
            return self.a
        if len(self) < 2:
            return None
        return np.gradient(self.v, self.t, axis=0)

    def head(self, n: int) -> ContactWindow:
        """The window of the first ``n`` samples (all if ``n`` exceeds the length)."""
        a = None if self.a is None else self.a[:n]
        return ContactWindow(self.t[:n], self.f[:n], self.v[:n], a)
