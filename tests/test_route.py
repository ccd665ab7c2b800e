"""Shortest routes round keep-out disks (``safewalk.safety.route``), against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safewalk.safety.route import (
    Keepouts,
    path_clear,
    segment_distances,
    segment_pair_distances,
    shortest_route,
)


def _true_length_round_one_disk(distance: float, radius: float) -> float:
    """Shortest path between two points at ``distance`` on either side of a disk's centre.

    Two tangents of length √(d² − R²) and the arc between the tangent points,
    R (π − 2 arccos(R/d)).
    """
    tangent = math.sqrt(distance ** 2 - radius ** 2)
    return 2.0 * tangent + radius * (math.pi - 2.0 * math.acos(radius / distance))


def _min_distance_along(start, route, centre) -> float:
    points = np.vstack((start, route.waypoints))
    return float(segment_distances(points[:-1], points[1:], np.asarray([centre])).min())


def test_segment_distances_closed_form():
    starts = np.array([[0.0, 0.0], [0.0, 0.0]])
    ends = np.array([[2.0, 0.0], [0.0, 0.0]])
    centres = np.array([[1.0, 0.5], [3.0, 0.0], [-1.0, 0.0]])
    d = segment_distances(starts, ends, centres)
    np.testing.assert_allclose(d[0], [0.5, 1.0, 1.0])
    np.testing.assert_allclose(d[1], [math.hypot(1.0, 0.5), 3.0, 1.0])  # a point segment


def test_clear_line_is_the_direct_route():
    route = shortest_route(np.zeros(2), np.array([3.0, 0.0]),
                           Keepouts.disks(np.array([[1.5, 1.0]]), np.array([0.5])), 0.2)
    assert route is not None and route.direct
    np.testing.assert_allclose(route.subgoal, [3.0, 0.0])
    assert route.length == pytest.approx(3.0)


def test_no_obstacles_is_the_direct_route():
    route = shortest_route(np.zeros(2), np.array([1.0, 1.0]),
                           Keepouts.disks(np.zeros((0, 2)), np.zeros(0)), 0.1)
    assert route is not None and route.direct and route.length == pytest.approx(math.sqrt(2))


@pytest.mark.parametrize("sides", [8, 12, 24])
def test_round_one_disk_within_the_polygon_bound(sides):
    radius, clearance, d = 0.5, 0.1, 2.0
    route = shortest_route(np.array([-d, 0.0]), np.array([d, 0.0]),
                           Keepouts.disks(np.zeros((1, 2)), np.array([radius])), clearance, sides)
    assert route is not None and not route.direct
    exact = _true_length_round_one_disk(d, radius + clearance)
    assert exact <= route.length <= exact / math.cos(math.pi / sides) + 1e-9
    # Never closer to the centre than the grown radius.
    assert _min_distance_along(np.array([-d, 0.0]), route, (0.0, 0.0)) >= (
        radius + clearance) * (1 - 1e-6)
    np.testing.assert_allclose(route.waypoints[-1], [d, 0.0])


def test_goal_inside_a_keepout_has_no_route():
    assert shortest_route(np.zeros(2), np.array([1.0, 0.1]),
                          Keepouts.disks(np.array([[1.0, 0.0]]), np.array([0.3])), 0.1) is None


def test_goal_ringed_by_overlapping_disks_has_no_route():
    angles = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
    ring = 1.0 * np.stack((np.cos(angles), np.sin(angles)), axis=1) + [3.0, 0.0]
    # Neighbours 0.39 m apart, radius 0.25: the disks overlap, no gap to pass.
    assert shortest_route(np.zeros(2), np.array([3.0, 0.0]),
                          Keepouts.disks(ring, np.full(16, 0.25)), 0.05) is None
    # The same ring with small disks leaves gaps.
    assert shortest_route(np.zeros(2), np.array([3.0, 0.0]),
                          Keepouts.disks(ring, np.full(16, 0.08)), 0.02) is not None


def test_two_boxes_across_the_path_go_round_the_pair():
    centres = np.array([[1.0, -0.4], [1.0, 0.4]])
    radii = np.array([0.49, 0.49])  # overlapping keep-outs: no way between them
    start, goal = np.array([0.0, 0.0]), np.array([3.2, 0.0])
    route = shortest_route(start, goal, Keepouts.disks(centres, radii), 0.15)
    assert route is not None and len(route.waypoints) > 1
    # The detour passes outside both grown disks, beyond |y| = 0.4 + 0.64.
    assert np.max(np.abs(route.waypoints[:, 1])) >= 0.4 + 0.64 - 1e-6
    for centre in centres:
        assert _min_distance_along(start, route, centre) >= 0.64 * (1 - 1e-6)
    assert path_clear(np.vstack((start, route.waypoints)), Keepouts.disks(centres, radii), 0.15)


def test_start_inside_the_clearance_leaves_without_entering_the_keepout():
    """The planner stalls on a barrier's zero level, inside the clearance band."""
    centres = np.array([[1.0, -0.4], [1.0, 0.4]])
    radii = np.array([0.49, 0.49])
    start = np.array([1.0 - math.sqrt(0.49 ** 2 - 0.4 ** 2) - 0.01, 0.0])  # just outside both
    route = shortest_route(start, np.array([3.2, 0.0]), Keepouts.disks(centres, radii), 0.15)
    assert route is not None
    for centre, radius in zip(centres, radii, strict=True):
        assert _min_distance_along(start, route, centre) >= radius - 1e-6


def test_straight_line_through_a_disk_is_not_clear():
    disk = Keepouts.disks(np.array([[1.0, 0.0]]), np.array([0.3]))
    assert not path_clear(np.array([[0.0, 0.0], [2.0, 0.0]]), disk, 0.0)
    assert path_clear(np.array([[0.0, 1.0], [2.0, 1.0]]), disk, 0.1)


def test_segment_pair_distances_closed_form():
    starts = np.array([[0.0, 0.0], [0.0, 2.0]])
    ends = np.array([[2.0, 0.0], [2.0, 2.0]])
    other_starts = np.array([[1.0, -1.0], [3.0, 0.5], [1.0, 0.5]])
    other_ends = np.array([[1.0, 1.0], [4.0, 0.5], [1.0, 0.5]])  # crossing, apart, a point
    d = segment_pair_distances(starts, ends, other_starts, other_ends)
    np.testing.assert_allclose(d[0], [0.0, math.hypot(1.0, 0.5), 0.5])
    np.testing.assert_allclose(d[1], [1.0, math.hypot(1.0, 1.5), 1.5])


def test_a_wall_across_the_way_is_passed_round_its_end():
    wall = Keepouts(np.array([[1.0, -1.0]]), np.array([[1.0, 3.0]]), np.array([0.3]))
    start, goal = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    route = shortest_route(start, goal, wall, 0.1)
    assert route is not None
    # Round the lower end (shorter): below y = −1 − 0.4.
    assert route.waypoints[:, 1].min() <= -1.4 + 1e-6
    points = np.vstack((start, route.waypoints))
    assert segment_pair_distances(points[:-1], points[1:], wall.starts,
                                  wall.ends).min() >= 0.4 * (1 - 1e-6)


def test_walls_either_side_leave_the_corridor_straight():
    walls = Keepouts(np.array([[-1.0, 0.9], [-1.0, -0.9]]), np.array([[5.0, 0.9], [5.0, -0.9]]),
                     np.array([0.33, 0.33]))
    route = shortest_route(np.zeros(2), np.array([3.2, 0.0]), walls, 0.15)
    assert route is not None and route.direct


def test_a_box_pair_across_a_dead_end_corridor_has_no_way_round():
    # Side walls and a back wall behind the start.
    walls = Keepouts(np.array([[-1.0, 0.9], [-1.0, -0.9], [-1.0, -0.9]]),
                     np.array([[5.0, 0.9], [5.0, -0.9], [-1.0, 0.9]]), np.full(3, 0.33))
    boxes = Keepouts.disks(np.array([[1.0, -0.4], [1.0, 0.4]]), np.array([0.49, 0.49]))
    assert shortest_route(np.zeros(2), np.array([3.2, 0.0]), walls + boxes, 0.15) is None
    # Only the heavy box and the walls: the way past it runs through the light box.
    assert shortest_route(np.zeros(2), np.array([3.2, 0.0]), walls + boxes.subset([0]),
                          0.0) is not None


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="clearance"):
        shortest_route(np.zeros(2), np.ones(2), Keepouts.disks(np.zeros((0, 2)), np.zeros(0)),
                       -0.1)
    with pytest.raises(ValueError, match="radii"):
        Keepouts(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(1))
