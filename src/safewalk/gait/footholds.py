"""The boxes' footprints as the feet meet them: grown footprints, clipped landings, clear paths.

Geometry for contact-aware stepping (``safewalk.control.contact``), on what the controller
perceives (each box's centre, half sizes and yaw) and on foot points, world x, y:

* Each box footprint is grown by the foot's extent along the box's axes (a foot of half length
  L and half width w, aligned with the heading, at relative yaw ψ reaches L|cos ψ| + w|sin ψ|
  along one box axis and L|sin ψ| + w|cos ψ| along the other) plus a clearance c. A foot
  point outside the grown rectangle keeps the foot at least c from the box (the rectangle
  bounds the exact Minkowski sum; it is conservative only at the corners). Grown with a
  ``side_overlap`` instead, a foot lane meets the footprint only if the foot would overlap the
  box's face by that much.
* ``land`` clips the straight path from lift-off to target (the swing's horizontal path,
  ``safewalk.gait.swing``) where it enters a grown footprint: the landing point moves back along
  the path to the entry point, or ``push_depth`` past it for a box the robot may push. Where
  the path starts inside one it may not go deeper. (Measured harmful as a stepping rule:
  ``FootholdConfig.clip_landing``.)
* ``free_distance`` is the clear path ahead of a point along the heading (negative inside a
  footprint when measured from behind): what caps the plan's speed before the feet meet a box.

Scalar math on a few boxes every tick (numpy's call overhead would dominate); MuJoCo-free.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from safewalk.config import FootholdConfig
from safewalk.geometry import Coordinates

__all__ = ["FootholdGuard", "Footprint", "Landing", "inside_depth", "segment_entry",
           "segment_span"]


class Footprint(NamedTuple):
    """A perceived box footprint grown for the foot, world frame.

    Attributes:
        cx: Centre x [m].
        cy: Centre y [m].
        cos: cos of the box yaw.
        sin: sin of the box yaw.
        hx: Grown half size along the box's x axis [m].
        hy: Grown half size along its y axis [m].
    """

    cx: float
    cy: float
    cos: float
    sin: float
    hx: float
    hy: float


class Landing(NamedTuple):
    """The guard's verdict on one landing target.

    Attributes:
        x: Landing point x, world [m].
        y: Landing point y, world [m].
        box: Index of the box that clipped the path, or −1 when it is clear.
        clipped: How far the landing point moved back along the path [m], ≥ 0.
    """

    x: float
    y: float
    box: int
    clipped: float


def segment_span(x0: float, y0: float, x1: float, y1: float,
                 footprint: Footprint) -> tuple[float, float] | None:
    """Where the segment p(s) = p₀ + s (p₁ − p₀), s ∈ [0, 1], is inside a rectangle.

    Slab method in the rectangle's frame: per axis the interval of s inside the slab
    |e·(p(s) − c)| ≤ h, intersected over both axes and [0, 1].

    Args:
        x0: Start x [m].
        y0: Start y [m].
        x1: End x [m].
        y1: End y [m].
        footprint: The rectangle.

    Returns:
        (s_in, s_out) ⊆ [0, 1], the parameters at which the segment enters and leaves the
        rectangle (s_in = 0 when the start is inside, s_out = 1 when the end is), or None
        when the segment misses it.
    """
    f = footprint
    # Start and direction in the rectangle's frame.
    rx, ry = x0 - f.cx, y0 - f.cy
    dx, dy = x1 - x0, y1 - y0
    start = (f.cos * rx + f.sin * ry, -f.sin * rx + f.cos * ry)
    direction = (f.cos * dx + f.sin * dy, -f.sin * dx + f.cos * dy)
    lo, hi = 0.0, 1.0
    for p, d, h in ((start[0], direction[0], f.hx), (start[1], direction[1], f.hy)):
        if abs(d) < 1e-12:
            if abs(p) > h:
                return None
            continue
        a, b = (-h - p) / d, (h - p) / d
        if a > b:
            a, b = b, a
        lo, hi = max(lo, a), min(hi, b)
        if lo > hi:
            return None
    return lo, hi


def segment_entry(x0: float, y0: float, x1: float, y1: float,
                  footprint: Footprint) -> float | None:
    """Where the segment p₀ → p₁ enters a rectangle: s_in of :func:`segment_span`, or None."""
    span = segment_span(x0, y0, x1, y1, footprint)
    return None if span is None else span[0]


def inside_depth(x: float, y: float, footprint: Footprint) -> float:
    """How deep a point is inside a rectangle: min over axes of h − |local coordinate| [m].

    Negative outside (then −the distance along the nearer axis, a lower bound of it).
    """
    f = footprint
    rx, ry = x - f.cx, y - f.cy
    return min(f.hx - abs(f.cos * rx + f.sin * ry), f.hy - abs(-f.sin * rx + f.cos * ry))


class FootholdGuard:
    """Keeps landing points clear of the boxes (module docstring).

    Args:
        config: Clearance and push depth.
        heading: The robot's heading [rad] (the foot's yaw).
        foot_half_length: Half length L of the foot from its tracked point [m].
        foot_half_width: Half width w of the foot [m].
    """

    def __init__(self, config: FootholdConfig, heading: float, foot_half_length: float,
                 foot_half_width: float) -> None:
        self.config = config
        self.heading = heading
        self.foot_half_length = foot_half_length
        self.foot_half_width = foot_half_width

    def footprints(self, centres: ArrayLike, half_sizes: ArrayLike,
                   yaws: Coordinates, side_overlap: float | None = None) -> list[Footprint]:
        """The boxes' footprints grown by the foot's extent and the clearance.

        Args:
            centres: Box centres, world (n, ≥ 2) [m].
            half_sizes: Half edge lengths of each footprint (n, 2) [m].
            yaws: Box yaws (n,) [rad].
            side_overlap: If given, the box axis nearer the lateral direction is grown only
                by the foot's extent less this overlap (no clearance): a foot lane then
                meets the footprint only if the foot would overlap the box's face by at least
                ``side_overlap`` [m] (negative: come within −``side_overlap`` of its side).
        """
        cfg = self.config
        out = []
        for centre, half, yaw in zip(np.asarray(centres), np.asarray(half_sizes), yaws,
                                     strict=True):
            rel = float(yaw) - self.heading
            c, s = abs(math.cos(rel)), abs(math.sin(rel))
            length, width = self.foot_half_length, self.foot_half_width
            grow_x = length * c + width * s + cfg.clearance
            grow_y = length * s + width * c + cfg.clearance
            if side_overlap is not None:
                # The box's y axis is the lateral one when the box is turned less than 45°.
                if c >= s:
                    grow_y = width * c + length * s - side_overlap
                else:
                    grow_x = width * s + length * c - side_overlap
            out.append(Footprint(
                float(centre[0]), float(centre[1]), math.cos(float(yaw)), math.sin(float(yaw)),
                float(half[0]) + grow_x, float(half[1]) + grow_y))
        return out

    def land(self, start: Coordinates, target: Coordinates,
             footprints: Sequence[Footprint], pushable: Sequence[bool]) -> Landing:
        """The landing point on the path from ``start`` to ``target`` clear of the boxes.

        Args:
            start: The swing foot's lift-off point, world (≥ 2,) [m].
            target: The stepping law's landing point, world (≥ 2,) [m].
            footprints: Grown footprints (:meth:`footprints`).
            pushable: Per box, whether the foot may push it (``push_depth`` past the entry).

        Returns:
            The clipped landing point and which box clipped it.
        """
        x0, y0 = float(start[0]), float(start[1])
        x1, y1 = float(target[0]), float(target[1])
        length = math.hypot(x1 - x0, y1 - y0)
        best, box = length, -1
        for i, footprint in enumerate(footprints):
            entry = segment_entry(x0, y0, x1, y1, footprint)
            if entry is None:
                continue
            if entry == 0.0 and inside_depth(x1, y1, footprint) <= inside_depth(
                    x0, y0, footprint):
                continue  # lifted beside the box and leading out of it: no deeper
            allowed = entry * length + (self.config.push_depth if pushable[i] else 0.0)
            if allowed < best:
                best, box = max(allowed, 0.0), i
        if box < 0 or length < 1e-9:
            return Landing(x1, y1, -1, 0.0)
        scale = best / length
        return Landing(x0 + (x1 - x0) * scale, y0 + (y1 - y0) * scale, box, length - best)

    def free_distance(self, x: float, y: float, footprints: Sequence[Footprint],
                      horizon: float, behind: float = 0.0) -> tuple[float, int]:
        """Clear path ahead of (x, y) along the heading, up to ``horizon`` [m].

        With ``behind`` > 0 the ray starts that far behind the point, so a point already
        inside a footprint (up to ``behind`` past its entry) gets a negative distance: how
        far it went in. A footprint the ray leaves before the point is behind it: passed,
        not in the way.

        Returns:
            (distance [m], the box that ends it or −1).
        """
        c, s = math.cos(self.heading), math.sin(self.heading)
        x0, y0 = x - behind * c, y - behind * s
        length = horizon + behind
        x1, y1 = x0 + length * c, y0 + length * s
        best, box = horizon, -1
        for i, footprint in enumerate(footprints):
            span = segment_span(x0, y0, x1, y1, footprint)
            if span is None or span[1] * length < behind:
                continue
            if span[0] * length - behind < best:
                best, box = span[0] * length - behind, i
        return best, box
