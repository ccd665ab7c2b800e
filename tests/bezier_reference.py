"""Test oracle: general, vectorised Bezier evaluators in Bernstein form.

A Bezier curve of degree n with control points c_i is

    B(s) = Σ_{i=0}^{n} C(n, i) sⁱ (1 − s)^{n−i} c_i,   s ∈ [0, 1],
    B'(s) = n Σ_{i=0}^{n−1} C(n−1, i) sⁱ (1 − s)^{n−1−i} (c_{i+1} − c_i).

The swing trajectory (``safewalk.gait.swing``) evaluates its curves in the power basis by
Horner's rule instead; ``test_swing.py`` checks that fast path against these.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _bernstein(n: int, s: float | FloatArray) -> FloatArray:
    """Bernstein basis of degree n at s, shape s.shape + (n + 1,)."""
    binomials = np.array([math.comb(n, i) for i in range(n + 1)], dtype=float)
    powers = np.arange(n + 1, dtype=float)
    s_col = np.asarray(s, dtype=float)[..., None]
    return binomials * s_col**powers * (1.0 - s_col) ** powers[::-1]


def _as_coeffs(coeffs: ArrayLike) -> FloatArray:
    """Control points as a float array of shape (n + 1,) or (n + 1, d), n ≥ 0."""
    c = np.asarray(coeffs, dtype=float)
    if c.ndim not in (1, 2) or c.shape[0] == 0:
        raise ValueError(f"Bezier coefficients must have shape (n+1,) or (n+1, d), got {c.shape}")
    return c


def bezier(coeffs: ArrayLike, s: ArrayLike) -> float | FloatArray:
    """B(s) of the control points ``coeffs`` ((n + 1,) or (n + 1, d)), s clipped to [0, 1].

    Returns:
        B(s), shape s.shape (scalar curve) or s.shape + (d,).
    """
    c = _as_coeffs(coeffs)
    return _bernstein(c.shape[0] - 1, np.clip(s, 0.0, 1.0)) @ c


def bezier_derivative(coeffs: ArrayLike, s: ArrayLike) -> float | FloatArray:
    """dB/ds at s clipped to [0, 1]: outside it, the one-sided end-point slope.

    Returns:
        dB/ds, shaped as :func:`bezier` returns.
    """
    c = _as_coeffs(coeffs)
    n = c.shape[0] - 1
    s_unit = np.clip(s, 0.0, 1.0)
    if n == 0:
        # A constant curve: zero slope, shaped like its value.
        return np.zeros(np.shape(s_unit) + c.shape[1:])
    return n * (_bernstein(n - 1, s_unit) @ np.diff(c, axis=0))
