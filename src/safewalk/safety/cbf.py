"""Disk control barrier functions on the double-integrator planning model.

Planning model (paper section 3.2): the horizontal base position φ ∈ ℝ² is a double integrator,

    x = [φ, φ̇] ∈ ℝ⁴,    φ̈ = u ∈ ℝ²  (u in m/s²).

Barrier (``docs/design.md`` §4.1: the printed sign is positive *inside* the disk, so it is
flipped here): for an obstacle with centre B, circumscribed radius r and margin ζ,

    h(x) = ‖φ − B‖² − (r² + ζ)   [m²],

so h ≥ 0 ⇔ ‖φ − B‖ ≥ √(r² + ζ), the safe set being the outside of the inflated disk.

Relative-degree formulation (``docs/design.md`` §4.2). With u an acceleration,
ḣ = 2(φ − B)ᵀ(φ̇ − Ḃ) does not depend on u: h has relative degree 2, and the printed condition
"ḣ(x, u) ≥ −α(h)" is not a constraint on u at all. This module uses the exponential
(higher-order) CBF of Nguyen & Sreenath / Xiao & Belta:

    ψ(x) = ḣ(x) + k₁ h(x),        enforce   ψ̇(x, u) + k₂ ψ(x) ≥ 0,

which expands to ḧ + (k₁ + k₂) ḣ + k₁k₂ h ≥ 0. With p = φ − B and v = φ̇ − Ḃ the relative
position and velocity, and the obstacle moving at constant velocity (B̈ = 0),

    ḧ = 2‖v‖² + 2pᵀu,

so the condition is the half-plane in u

    (2p)ᵀ u ≥ −2‖v‖² − (k₁ + k₂) ḣ − k₁k₂ h.                                  (★)

Why this and not a velocity-level filter on a single integrator: it keeps the paper's planning
model (a double integrator whose state the H-LIP layer tracks, the filtered state being smooth
in velocity), keeps the QP affine in the planner's input as the paper's QP requires, and
the characteristic polynomial (s + k₁)(s + k₂) with k₁, k₂ > 0 gives forward invariance of
{h ≥ 0} ∩ {ψ ≥ 0} in continuous time. Caveats the caller must budget for: (i) invariance needs
ψ(x₀) ≥ 0 at the start, i.e. an approach rate −ḣ ≤ k₁h (otherwise ψ recovers
exponentially and h may dip below zero first); (ii) a zero-order-hold input at sample time dt
violates (★) between samples by O(dt), which the margin ζ (or a slightly larger k) must cover;
(iii) at p = 0 (φ at the obstacle centre) the gradient vanishes and (★) no longer constrains u.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

Vec2 = NDArray[np.float64] | Sequence[float]
"""A planar vector (x, y): a shape-(2,) array or a pair of floats."""


@dataclass(frozen=True)
class DiskBarrier:
    """A static or moving disk obstacle in the horizontal plane.

    Attributes:
        center: Obstacle centre B = (x, y) in the world frame [m].
        radius: Circumscribed radius r ≥ 0 of the footprint, centre-to-vertex [m].
        margin: Conservative margin ζ ≥ 0 added to r² [m²]; see `margin_for_extent`.
    """

    center: tuple[float, float]
    radius: float
    margin: float = 0.0
    # Cached derived values: the centre as an array and r² + ζ, so the per-tick constraint
    # evaluation does no conversion. Excluded from init/compare/repr.
    _center: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _threshold: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64)
        if center.shape != (2,) or not np.all(np.isfinite(center)):
            raise ValueError(f"center must be 2 finite numbers [m], got {self.center!r}")
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError(f"radius must be finite and >= 0 [m], got {self.radius!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise ValueError(f"margin must be finite and >= 0 [m^2], got {self.margin!r}")
        center.setflags(write=False)
        object.__setattr__(self, "center", (float(center[0]), float(center[1])))
        object.__setattr__(self, "_center", center)
        object.__setattr__(self, "_threshold", self.radius**2 + self.margin)

    def value(self, position: Vec2) -> float:
        """Barrier value h = ‖φ − B‖² − (r² + ζ) [m²] at a planar position φ [m]."""
        dx = float(position[0]) - self.center[0]
        dy = float(position[1]) - self.center[1]
        return dx * dx + dy * dy - self._threshold


def barrier_constraint(
    x: NDArray[np.float64],
    barrier: DiskBarrier,
    k1: float,
    k2: float,
    obstacle_velocity: Vec2 | None = None,
) -> tuple[NDArray[np.float64], float, float]:
    """Affine exponential-CBF condition (★) of one disk barrier, aᵀu ≥ b.

    Implements a = 2p and b = −2‖v‖² − (k₁ + k₂)ḣ − k₁k₂h with p = φ − B, v = φ̇ − Ḃ,
    h = ‖p‖² − (r² + ζ) and ḣ = 2pᵀv (module docstring). A moving obstacle is handled in
    relative coordinates under a constant-velocity assumption (B̈ = 0).

    Args:
        x: Planner state [φx, φy, φ̇x, φ̇y] in m and m/s, shape (4,).
        barrier: The obstacle.
        k1: First class-K gain k₁ > 0 [1/s] (ψ = ḣ + k₁h).
        k2: Second class-K gain k₂ > 0 [1/s] (ψ̇ + k₂ψ ≥ 0).
        obstacle_velocity: Ḃ [m/s], shape (2,); None for a static obstacle.

    Returns:
        ``(a, b, h)``: the constraint row a [m] (shape (2,)), the bound b [m²/s²] of
        aᵀu ≥ b for u in m/s², and the barrier value h [m²].

    Raises:
        ValueError: If k1 or k2 is not positive.
    """
    if not k1 > 0.0:
        raise ValueError(f"k1 must be > 0 [1/s], got {k1!r}")
    if not k2 > 0.0:
        raise ValueError(f"k2 must be > 0 [1/s], got {k2!r}")
    # Plain float arithmetic: for 2-vectors it is several times faster than numpy calls,
    # and this runs once per obstacle per planner tick.
    cx, cy = barrier.center
    px = float(x[0]) - cx
    py = float(x[1]) - cy
    vx = float(x[2])
    vy = float(x[3])
    if obstacle_velocity is not None:
        vx -= float(obstacle_velocity[0])
        vy -= float(obstacle_velocity[1])
    h = px * px + py * py - barrier._threshold
    h_dot = 2.0 * (px * vx + py * vy)
    b = -2.0 * (vx * vx + vy * vy) - (k1 + k2) * h_dot - k1 * k2 * h
    a = np.array((2.0 * px, 2.0 * py))
    return a, b, h


@dataclass(frozen=True)
class SegmentBarrier:
    """A static wall: the band within ``radius`` of a segment in the horizontal plane.

    h(φ) = d(φ)² − ρ² [m²] with d the distance from φ to the segment [a, b] and ρ the wall's
    half thickness plus the robot's reach (`margin_for_extent` for a wall: ρ = t/2 + d + e).

    Attributes:
        start: Segment start a = (x, y) [m].
        end: Segment end b = (x, y) [m]; distinct from the start.
        radius: ρ > 0 [m].
    """

    start: tuple[float, float]
    end: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        for name in ("start", "end"):
            point = np.asarray(getattr(self, name), dtype=np.float64)
            if point.shape != (2,) or not np.all(np.isfinite(point)):
                raise ValueError(f"{name} must be 2 finite numbers [m], got "
                                 f"{getattr(self, name)!r}")
            object.__setattr__(self, name, (float(point[0]), float(point[1])))
        if math.dist(self.start, self.end) <= 0.0:
            raise ValueError("start and end must differ")
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"radius must be finite and > 0 [m], got {self.radius!r}")

    def nearest(self, position: Vec2) -> tuple[float, float, bool]:
        """Closest point q of the segment to φ, and whether it is inside (not an end) [m]."""
        ax, ay = self.start
        dx, dy = self.end[0] - ax, self.end[1] - ay
        s = ((float(position[0]) - ax) * dx + (float(position[1]) - ay) * dy) / (
            dx * dx + dy * dy)
        inside = 0.0 < s < 1.0
        s = min(max(s, 0.0), 1.0)
        return ax + s * dx, ay + s * dy, inside

    def value(self, position: Vec2) -> float:
        """Barrier value h = d² − ρ² [m²] at a planar position φ [m]."""
        qx, qy, _ = self.nearest(position)
        px, py = float(position[0]) - qx, float(position[1]) - qy
        return px * px + py * py - self.radius * self.radius


def segment_constraint(x: NDArray[np.float64], barrier: SegmentBarrier, k1: float,
                       k2: float) -> tuple[NDArray[np.float64], float, float]:
    """Affine exponential-CBF condition of a wall barrier, aᵀu ≥ b.

    With q the segment's closest point to φ and p = φ − q: h = ‖p‖² − ρ² and ḣ = 2pᵀφ̇ (d² is
    C¹: along the segment p ⟂ the segment, past an end p points from that end). The second
    derivative is ḧ = 2(nᵀφ̇)² + 2pᵀu beside the segment (n its unit normal: only the normal
    motion changes d) and 2‖φ̇‖² + 2pᵀu past an end (a disk round it), so as for the disk (★)

        (2p)ᵀ u ≥ −2 w − (k₁ + k₂) ḣ − k₁k₂ h,   w = (nᵀφ̇)² or ‖φ̇‖².

    Args:
        x: Planner state [φx, φy, φ̇x, φ̇y] in m and m/s, shape (4,).
        barrier: The wall.
        k1: First class-K gain k₁ > 0 [1/s].
        k2: Second class-K gain k₂ > 0 [1/s].

    Returns:
        ``(a, b, h)`` as :func:`barrier_constraint`.
    """
    if not (k1 > 0.0 and k2 > 0.0):
        raise ValueError(f"k1 and k2 must be > 0 [1/s], got {k1!r}, {k2!r}")
    qx, qy, inside = barrier.nearest(x)
    px, py = float(x[0]) - qx, float(x[1]) - qy
    vx, vy = float(x[2]), float(x[3])
    h = px * px + py * py - barrier.radius * barrier.radius
    h_dot = 2.0 * (px * vx + py * vy)
    if inside:
        dx, dy = barrier.end[0] - barrier.start[0], barrier.end[1] - barrier.start[1]
        normal_speed = (vx * dy - vy * dx) / math.hypot(dx, dy)
        w = normal_speed * normal_speed
    else:
        w = vx * vx + vy * vy
    b = -2.0 * w - (k1 + k2) * h_dot - k1 * k2 * h
    return np.array((2.0 * px, 2.0 * py)), b, h


def footprint_radius(size_xy: ArrayLike) -> float:
    """Centre-to-vertex distance of a rectangular footprint, r = ½√(sx² + sy²) [m].

    This is the paper's r_i ("maximum distance between the center and the vertex"). It does not
    depend on the box's yaw: the circumscribed disk about the centre is rotation invariant.

    Args:
        size_xy: Full edge lengths (sx, sy) of the footprint [m]. MuJoCo box geoms store
            half-extents, so pass ``2 * geom_size[:2]``.

    Returns:
        The circumscribed radius r [m].

    Raises:
        ValueError: If the sizes are not two finite non-negative numbers.
    """
    size = np.asarray(size_xy, dtype=np.float64)
    if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size < 0.0):
        raise ValueError(f"size_xy must be 2 finite edge lengths >= 0 [m], got {size_xy!r}")
    return 0.5 * math.hypot(float(size[0]), float(size[1]))


def margin_for_extent(radius: float, extent: float) -> float:
    """Margin ζ = (r + d)² − r² = 2rd + d² [m²] that keeps a robot of extent d clear.

    With this ζ, h ≥ 0 ⇔ ‖φ − B‖ ≥ r + d: the pelvis point φ stays at least the robot's
    horizontal extent d (legs, feet, tracking error) outside the circumscribed disk.

    Args:
        radius: Circumscribed obstacle radius r ≥ 0 [m].
        extent: Robot extent d ≥ 0 around φ [m].

    Returns:
        The margin ζ [m²].

    Raises:
        ValueError: If radius or extent is negative or not finite.
    """
    if not (math.isfinite(radius) and radius >= 0.0):
        raise ValueError(f"radius must be finite and >= 0 [m], got {radius!r}")
    if not (math.isfinite(extent) and extent >= 0.0):
        raise ValueError(f"extent must be finite and >= 0 [m], got {extent!r}")
    return extent * (2.0 * radius + extent)
