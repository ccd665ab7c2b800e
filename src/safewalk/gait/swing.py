"""Bezier curves and the swing-foot trajectory.

A Bezier curve of degree n in Bernstein form is

    B(s) = Σ_{i=0}^{n} C(n, i) sⁱ (1 − s)^{n−i} c_i,   s ∈ [0, 1].

The swing trajectory runs in the control loop (500 Hz by default) with fixed control points,
so it converts its curves once to the power basis (:func:`bezier_to_power`) and evaluates value
and slope together by Horner's rule in plain Python floats: a few µs instead of ~20 µs of small
numpy calls in Bernstein form (the form the tests check it against).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.geometry import Coordinates

FloatArray = NDArray[np.float64]


def bezier_to_power(coeffs: ArrayLike) -> tuple[float, ...]:
    """Power-basis coefficients (a_0, …, a_n) of a scalar Bezier curve, B(s) = Σ_k a_k s^k.

    Expanding (1 − s)^{n−i} binomially gives a_k = C(n, k) Σ_{i≤k} (−1)^{k−i} C(k, i) c_i.

    Args:
        coeffs: Control points of a scalar curve, shape (n + 1,).

    Returns:
        The n + 1 power-basis coefficients, lowest order first.
    """
    c = np.asarray(coeffs, dtype=float)
    if c.ndim != 1 or c.shape[0] == 0:
        raise ValueError(f"bezier_to_power needs the control points of a scalar curve, shape "
                         f"(n + 1,) with n >= 0, got shape {c.shape}")
    n = c.shape[0] - 1
    return tuple(
        math.comb(n, k) * math.fsum((-1) ** (k - i) * math.comb(k, i) * c[i] for i in range(k + 1))
        for k in range(n + 1)
    )


def _horner(power_coeffs: tuple[float, ...], s: float) -> tuple[float, float]:
    """Value and slope (P(s), P'(s)) of a power-basis polynomial by Horner's rule."""
    value = 0.0
    slope = 0.0
    for a in reversed(power_coeffs):
        slope = slope * s + value
        value = value * s + a
    return value, slope


# Horizontal blend 0 → 1 with zero slope at lift-off and landing (doubled end control points).
XY_BLEND_COEFFS = (0.0, 0.0, 1.0, 1.0, 1.0)
_XY_BLEND_POWER = bezier_to_power(XY_BLEND_COEFFS)


@dataclass(frozen=True, eq=False)
class SwingTrajectory:
    """Swing-foot trajectory of one step, re-targeted every tick.

    Horizontal: xy(s) = start_xy + (target_xy − start_xy) b(s), b the Bezier [0, 0, 1, 1, 1].
    Vertical, with zmax = ``apex_height`` and d = ``strike_depth``:

        z(s) = ground_z + Z(s) + (start_z − ground_z)(1 − b(s)),
        Z = Bezier [0, 0, zmax/3, zmax, zmax, zmax/2, 0, 0, −d]  (``docs/design.md`` §5.7),

    so the foot leaves from its actual height (the blend fades the lift-off offset with the
    same zero-slope profile as xy) and ends d below the floor so that it surely strikes.
    ``apex_height`` is the control-point height zmax, not the peak: the foot peaks at
    ≈ 0.658 zmax near s ≈ 0.45, 0.13 m for the shipped zmax 0.20 m.

    Compared by identity (``eq=False``): field-wise ``==`` on an ndarray field is ambiguous.

    Attributes:
        start: Lift-off foot position in the world frame [m], shape (3,).
        apex_height: Control-point height zmax of the vertical curve above the floor [m], ≥ 0.
        strike_depth: Depth d of the end point below the floor [m], ≥ 0.
        ground_z: Height of the foot point when resting on the floor [m].
    """

    start: FloatArray
    apex_height: float
    strike_depth: float
    ground_z: float
    _z_power: tuple[float, ...] = field(init=False, repr=False)
    # ``start`` as Python floats: `evaluate`'s scalar math on numpy scalars costs several
    # times as much.
    _start_xyz: tuple[float, float, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        start = np.array(self.start, dtype=float)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"SwingTrajectory.start must be 3 finite numbers, got {self.start!r}")
        start.flags.writeable = False
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "_start_xyz", (float(start[0]), float(start[1]),
                                                float(start[2])))
        for name in ("apex_height", "strike_depth"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SwingTrajectory.{name} must be finite and >= 0, got {value!r}")
        if not math.isfinite(self.ground_z):
            raise ValueError(f"SwingTrajectory.ground_z must be finite, got {self.ground_z!r}")
        object.__setattr__(self, "_z_power", bezier_to_power(self.z_coeffs))

    @property
    def z_coeffs(self) -> tuple[float, ...]:
        """Control points of the vertical curve Z(s) relative to ``ground_z`` [m]."""
        zmax = self.apex_height
        return (0.0, 0.0, zmax / 3.0, zmax, zmax, zmax / 2.0, 0.0, 0.0, -self.strike_depth)

    def evaluate(
        self, target_xy: Coordinates, s: float, duration: float
    ) -> tuple[FloatArray, FloatArray]:
        """Foot position and velocity at phase s of the swing.

        Velocity is dxyz/ds · ds/dt with ds/dt = 1/duration. It treats the target as fixed:
        the target is re-planned every tick and its rate of change is not included. Past the
        ends (s clipped) the velocity keeps the end slope: at s ≥ 1 that is the downward
        −8 d/duration that drives the foot into the floor, and zero in xy.

        Args:
            target_xy: Landing point in the world frame [m], shape (2,).
            s: Swing phase (elapsed swing time / duration), clipped to [0, 1].
            duration: Swing duration [s], > 0.

        Returns:
            ``(position, velocity)`` in the world frame [m], [m/s], shape (3,) each.
        """
        if not duration > 0.0:
            raise ValueError(f"SwingTrajectory.evaluate duration must be > 0, got {duration!r}")
        s_unit = min(max(float(s), 0.0), 1.0)
        blend, blend_slope = _horner(_XY_BLEND_POWER, s_unit)
        z_curve, z_slope = _horner(self._z_power, s_unit)
        x0, y0, z0 = self._start_xyz
        dx = float(target_xy[0]) - x0
        dy = float(target_xy[1]) - y0
        z_offset = z0 - self.ground_z
        rate = 1.0 / duration
        position = np.array(
            [x0 + dx * blend, y0 + dy * blend, self.ground_z + z_curve + z_offset * (1.0 - blend)]
        )
        velocity = np.array(
            [
                dx * blend_slope * rate,
                dy * blend_slope * rate,
                (z_slope - z_offset * blend_slope) * rate,
            ]
        )
        return position, velocity


def poke_profile(s: float, start: float = 0.25, end: float = 0.85) -> tuple[float, float]:
    """Smooth out-and-back bump for a poke superimposed on a swing, and its s-derivative.

    b(s) = sin²(π (s − s₀)/(s₁ − s₀)) on [s₀, s₁], zero outside: it leaves and rejoins the swing
    path with zero slope, peaking at the middle of the window with b = 1.

    Args:
        s: Swing phase in [0, 1].
        start: Phase s₀ at which the poke begins.
        end: Phase s₁ at which it is back on the path.

    Returns:
        ``(b, db/ds)``.
    """
    if not 0.0 <= start < end <= 1.0:
        raise ValueError(f"poke_profile needs 0 <= start < end <= 1, got {start!r}, {end!r}")
    if s <= start or s >= end:
        return 0.0, 0.0
    width = end - start
    angle = math.pi * (s - start) / width
    return math.sin(angle) ** 2, math.pi / width * math.sin(2.0 * angle)
