"""Routes round the hard obstacles: a shortest path over the free plane, as sub-goals.

The CBF safety planner is local: with every barrier on the way hard it stops in front of them
(a stall, not a fall). This layer looks further: it plans the shortest planar path from the
planner's position to the goal that stays clear of a set of keep-outs, and hands the planner
the path's corners as its reference; the CBF filter keeps the last word.

A keep-out is a capsule: the points within R_i of a core segment [a_i, b_i] (`Keepouts`). A
box's is the disk where its barrier is negative (a = b its centre, R_i = √(r_i² + ζ_i),
``SafetyPlanner.keepout_radii``), a wall's the band round its centre line. Each is grown by a
clearance c. A shortest path among them wraps round them; it is approximated from outside by
the regular n-gons circumscribing the grown circles at the core's end points (vertices at
radius (R_i + c) / cos(π/n), edges tangent to the circle), whose visibility graph (start, goal
and every vertex outside all grown keep-outs, joined where the segment keeps at least R_j + c
from every core) is searched with Dijkstra's algorithm (``scipy.sparse.csgraph``). Round a
disk the path is at most 1/cos(π/n) − 1 longer than the true one (1.1 % at n = 12), and it is
never closer to a core than R_i + c. The start may lie inside a grown keep-out's polygon (the
planner stops at its barrier's zero level, inside the clearance): segments from it need only
keep out of the keep-out itself (R_i, or the start's own distance if smaller), so they may cut
the clearance on the way out. The same holds for a goal there; a goal inside a keep-out itself
has no route. Pure numpy and scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

_INSIDE_SLACK = 1e-6
"""How far a segment from a point inside a grown disk may dip below that point's distance [m]."""


@dataclass(frozen=True)
class Route:
    """A collision-free polyline from the start to the goal.

    Attributes:
        waypoints: The corners after the start, the goal last (k, 2) [m].
        length: Total length from the start [m].
    """

    waypoints: NDArray[np.float64]
    length: float

    @property
    def subgoal(self) -> NDArray[np.float64]:
        """The first corner: where the planner should head now [m]."""
        return self.waypoints[0]

    @property
    def direct(self) -> bool:
        """Whether the route is the straight segment to the goal."""
        return len(self.waypoints) == 1


@dataclass(frozen=True)
class Keepouts:
    """Capsule keep-outs: the points within ``radii[i]`` of the segment [starts[i], ends[i]].

    Attributes:
        starts: Core segment starts (k, 2) [m].
        ends: Core segment ends (k, 2) [m]; equal to the start for a disk.
        radii: Radius R_i round each core (k,) [m].
    """

    starts: NDArray[np.float64]
    ends: NDArray[np.float64]
    radii: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("starts", "ends"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), float).reshape(-1, 2))
        object.__setattr__(self, "radii", np.asarray(self.radii, float).reshape(-1))
        if not len(self.starts) == len(self.ends) == len(self.radii):
            raise ValueError(f"{len(self.starts)} starts, {len(self.ends)} ends but "
                             f"{len(self.radii)} radii")

    @classmethod
    def disks(cls, centres: ArrayLike, radii: ArrayLike) -> Keepouts:
        """Disks of the given centres (k, ≥2) and radii (k,) [m]."""
        points = np.asarray(centres, float)
        points = points[:, :2] if points.ndim == 2 else points.reshape(-1, 2)
        return cls(points, points.copy(), np.asarray(radii, float))

    def __len__(self) -> int:
        return len(self.radii)

    def __add__(self, other: Keepouts) -> Keepouts:
        return Keepouts(np.vstack((self.starts, other.starts)),
                        np.vstack((self.ends, other.ends)),
                        np.concatenate((self.radii, other.radii)))

    def subset(self, indices: list[int] | tuple[int, ...]) -> Keepouts:
        """The keep-outs at ``indices``."""
        idx = list(indices)
        return Keepouts(self.starts[idx], self.ends[idx], self.radii[idx])

    def distances(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance from each point (m, 2) to each core (m, k) [m]."""
        return segment_distances(self.starts, self.ends, points).T


def segment_distances(starts: NDArray[np.float64], ends: NDArray[np.float64],
                      centres: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from each centre to each segment [m].

    d = ‖c − (a + s (b − a))‖ with s = clip((c − a)·(b − a) / ‖b − a‖², 0, 1).

    Args:
        starts: Segment start points (m, 2) [m].
        ends: Segment end points (m, 2) [m].
        centres: Points (k, 2) [m].

    Returns:
        Distances (m, k) [m].
    """
    ab = ends - starts                                  # (m, 2)
    ac = centres[None, :, :] - starts[:, None, :]       # (m, k, 2)
    length_sq = np.einsum("ij,ij->i", ab, ab)[:, None]  # (m, 1)
    along = np.einsum("ikj,ij->ik", ac, ab)
    s = np.clip(np.divide(along, length_sq, out=np.zeros_like(along), where=length_sq > 0),
                0.0, 1.0)
    nearest = starts[:, None, :] + s[..., None] * ab[:, None, :]
    return np.linalg.norm(centres[None, :, :] - nearest, axis=2)


def segment_pair_distances(starts: NDArray[np.float64], ends: NDArray[np.float64],
                           other_starts: NDArray[np.float64],
                           other_ends: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance between each segment of one set (m) and each of another (k) [m], (m, k).

    Zero where two segments cross; otherwise the least of the four end-point-to-segment
    distances (the closest points of two disjoint segments include an end point).
    """
    ends_to_other = np.minimum(segment_distances(other_starts, other_ends, starts),
                               segment_distances(other_starts, other_ends, ends)).T
    other_to_ends = np.minimum(segment_distances(starts, ends, other_starts),
                               segment_distances(starts, ends, other_ends))
    distance = np.minimum(ends_to_other, other_to_ends)

    def side(p: NDArray[np.float64], q: NDArray[np.float64],
             r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Sign of the turn p → q → r (cross product), broadcast."""
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    a, b = starts[:, None, :], ends[:, None, :]
    c, d = other_starts[None, :, :], other_ends[None, :, :]
    crossing = ((side(a, b, c) * side(a, b, d) < 0) & (side(c, d, a) * side(c, d, b) < 0))
    return np.where(crossing, 0.0, distance)


def shortest_route(start: NDArray[np.float64], goal: NDArray[np.float64], keepouts: Keepouts,
                   clearance: float, sides: int = 12) -> Route | None:
    """The shortest path from ``start`` to ``goal`` clear of the grown keep-outs.

    Args:
        start: Start x, y [m].
        goal: Goal x, y [m].
        keepouts: The keep-outs; may be empty.
        clearance: Growth c of every keep-out [m], ≥ 0.
        sides: Sides n of the circumscribing polygons, ≥ 3.

    Returns:
        The route, or None when none exists (the goal inside a keep-out, or the free plane
        between start and goal cut by overlapping keep-outs).

    Raises:
        ValueError: On a negative clearance or fewer than 3 sides.
    """
    if clearance < 0.0 or sides < 3:
        raise ValueError(f"clearance must be >= 0 and sides >= 3, got {clearance!r}, {sides!r}")
    start = np.asarray(start, float)[:2]
    goal = np.asarray(goal, float)[:2]
    if np.any(keepouts.distances(goal[None, :])[0] < keepouts.radii):
        return None
    grown = keepouts.radii + clearance
    angles = 2.0 * math.pi * (np.arange(sides) + 0.5) / sides
    ring = np.stack((np.cos(angles), np.sin(angles)), axis=1) / math.cos(math.pi / sides)
    capsule = np.any(keepouts.ends != keepouts.starts, axis=1)
    centres = np.vstack((keepouts.starts, keepouts.ends[capsule]))
    ring_radii = np.concatenate((grown, grown[capsule]))
    corners = (centres[:, None, :] + ring_radii[:, None, None] * ring[None]).reshape(-1, 2)
    # A corner inside another grown keep-out (overlapping keep-outs) is not free.
    corners = corners[np.all(keepouts.distances(corners) >= grown * (1.0 - _INSIDE_SLACK),
                             axis=1)]
    nodes = np.vstack((start, goal, corners))
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    free = _segments_free(nodes[i], nodes[j], keepouts, clearance, sides)
    lengths = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    if free[0]:  # start–goal is the first pair: the straight segment is clear
        return Route(goal[None, :].copy(), float(lengths[0]))
    weights = np.full((n, n), np.inf)
    weights[i[free], j[free]] = lengths[free]
    weights[j[free], i[free]] = lengths[free]
    graph = csgraph_from_dense(weights, null_value=np.inf)
    distance, previous = dijkstra(graph, indices=0, return_predecessors=True)
    if not np.isfinite(distance[1]):
        return None
    path = [1]
    while path[-1] != 0:
        path.append(int(previous[path[-1]]))
    return Route(nodes[path[-2::-1]].copy(), float(distance[1]))


def path_clear(points: NDArray[np.float64], keepouts: Keepouts, clearance: float,
               sides: int = 12) -> bool:
    """Whether the polyline through ``points`` (m, 2) keeps clear of the keep-outs.

    The test :func:`shortest_route` applies to each of its edges, so a route it returned stays
    clear from any point along it.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    if len(points) < 2:
        return True
    return bool(np.all(_segments_free(points[:-1], points[1:], keepouts, clearance, sides)))


def _segments_free(starts: NDArray[np.float64], ends: NDArray[np.float64], keepouts: Keepouts,
                   clearance: float, sides: int) -> NDArray[np.bool_]:
    """Which segments keep their allowed distance from every keep-out (m,).

    The allowed distance from keep-out i is its grown radius R_i + c; when an end point
    already lies within its polygon, the keep-out itself (R_i, or that end's distance if
    smaller): the clearance is a preference a segment may cut while leaving, the keep-out is
    the barrier's.
    """
    if not len(keepouts):
        return np.ones(len(starts), bool)
    radii = keepouts.radii
    grown = radii + clearance
    end_distance = np.minimum(keepouts.distances(starts), keepouts.distances(ends))
    polygon = grown / math.cos(math.pi / sides) * (1.0 - _INSIDE_SLACK)  # below its corners
    allowed = np.where(end_distance < polygon[None, :],
                       np.minimum(radii[None, :], end_distance) - _INSIDE_SLACK,
                       grown[None, :] * (1.0 - _INSIDE_SLACK))
    distance = segment_pair_distances(starts, ends, keepouts.starts, keepouts.ends)
    return np.all(distance >= allowed, axis=1)
