"""Test oracles for ``safewalk.gait.dob``: the transfer functions of the Q-filter and the plant.

Polynomial coefficients in descending powers of z, as ``np.polyval`` and (after dividing
numerator and denominator by the highest power) ``scipy.signal.lfilter`` take them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from safewalk.gait.dob import QFilter
from safewalk.gait.hlip import HlipModel

FloatArray = NDArray[np.float64]


def q_filter_transfer_function(q: QFilter) -> tuple[FloatArray, FloatArray]:
    """Q(z) = (1 − a)ⁿ z^{n−1} / (z − a)ⁿ of the filter's pole a and order n.

    Returns:
        ``(num, den)``, lengths n and n + 1.
    """
    num = np.zeros(q.order)
    num[0] = (1.0 - q.pole) ** q.order
    return num, np.poly(np.full(q.order, q.pole))


def velocity_transfer_function(model: HlipModel) -> tuple[FloatArray, FloatArray]:
    """Nominal P_n(z) = C (zI − A)⁻¹ B with C = [0, 1], from the model's A and B.

    For a 2×2 A, C adj(zI − A) B = b₂ z + (a₂₁ b₁ − a₁₁ b₂) and det(zI − A) = z² − tr(A) z + det A.

    Returns:
        ``(num, den)``, lengths 2 and 3.
    """
    a, b = model.A, model.B
    num = np.array([b[1], a[1, 0] * b[0] - a[0, 0] * b[1]])
    den = np.array([1.0, -np.trace(a), np.linalg.det(a)])
    return num, den
