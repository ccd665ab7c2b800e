"""Stall detection and detours of the safety planner (``safewalk.behaviour.detour``)."""

from __future__ import annotations

import numpy as np
import pytest

from safewalk.behaviour.detour import Detour
from safewalk.config import RouteConfig

PAIR = np.array([[1.0, -0.4], [1.0, 0.4]])
PAIR_RADII = [0.49, 0.49]
GOAL = np.array([3.2, 0.0])
STOPPED = np.zeros(2)


def _detour(radii=PAIR_RADII, **overrides) -> Detour:
    return Detour(RouteConfig(**overrides), GOAL, goal_tolerance=0.1, box_radii=radii)


def test_a_moving_planner_keeps_its_goal_reference():
    detour = _detour()
    for k in range(100):
        assert detour.reference(0.05 * k, np.array([0.05 * k, 0.0]), np.array([0.2, 0.0]),
                                PAIR, ()) is None
    assert detour.engaged_s is None


def test_stall_is_declared_after_the_stall_time():
    detour = _detour(stall_time_s=2.0)
    position = np.array([0.5, 0.0])
    times = np.arange(0.0, 3.0, 0.005)
    first = next(t for t in times
                 if detour.reference(t, position, STOPPED, PAIR, ()) is not None)
    assert first == pytest.approx(2.0, abs=0.006)
    assert detour.engaged_s == pytest.approx(first) and detour.trigger == "stall"


def test_a_planner_at_the_goal_is_not_stalled():
    detour = _detour(stall_time_s=0.5)
    for k in range(400):
        assert detour.reference(0.005 * k, GOAL + 0.05, STOPPED, PAIR, ()) is None


def _stall(detour: Detour, position, hard=(0, 1), boxes=PAIR):
    """Call the detour with the planner stopped at ``position`` until it takes over."""
    t = 0.0
    while detour.engaged_s is None:
        out = detour.reference(t, position, STOPPED, boxes, hard)
        t += 0.005
    return t, out


def test_a_pair_not_to_push_shuts_the_way_at_once():
    detour = _detour(stall_time_s=10.0)
    subgoal = detour.reference(0.0, np.array([0.0, 0.0]), np.array([0.3, 0.0]), PAIR,
                               (0, 1))
    assert detour.trigger == "shut" and detour.engaged_s == 0.0
    assert subgoal[0] < 1.0 and abs(subgoal[1]) > 0.4


def test_the_way_round_the_heavy_box_through_the_light_one_is_left_to_the_filter():
    """The paper's case: only the heavy box is hard; going round it pushes the light one."""
    detour = _detour(stall_time_s=10.0)
    for k in range(200):
        assert detour.reference(0.05 * k, np.array([0.0, 0.0]), np.array([0.3, 0.0]), PAIR,
                                (0,)) is None


def test_stalled_in_front_of_the_pair_heads_round_it():
    detour = _detour(stall_time_s=0.1)
    _, subgoal = _stall(detour, np.array([0.5, 0.0]), hard=())
    assert subgoal is not None and detour.trigger == "stall"
    assert subgoal[0] < 1.0 and abs(subgoal[1]) > 0.4  # a corner beside the pair, not the goal
    report = detour.report()
    assert not report.blocked and report.routed_round == (0, 1) and report.replans == 1
    assert report.waypoints[-1] == tuple(GOAL)


def test_the_detour_side_does_not_flip_between_replans():
    detour = _detour(stall_time_s=0.1, replan_hz=10.0)
    t, subgoal = _stall(detour, np.array([0.5, 0.0]))
    side = np.sign(subgoal[1])
    # The symmetric layout: replans from the start point and from across the centre line.
    for k, y in enumerate([0.0, -0.01 * side, -0.02 * side, 0.0]):
        out = detour.reference(t + 0.1 * (k + 1), np.array([0.5, y]), STOPPED, PAIR,
                               (0, 1))
        assert np.sign(out[1]) == side


def test_corners_in_sight_are_skipped():
    detour = _detour(stall_time_s=0.1, replan_hz=0.01)  # no replan during the walk
    _, first = _stall(detour, np.array([0.5, 0.0]))
    side = np.sign(first[1])
    # Beside the pair, past its end: the goal is in sight, it is the subgoal.
    out = detour.reference(10.0, np.array([1.7, side * 1.1]), np.array([0.3, 0.0]), PAIR,
                           (0, 1))
    np.testing.assert_allclose(out, GOAL)


def _ring(n: int = 16) -> np.ndarray:
    """Centres of ``n`` disks on a 1 m circle round the goal, the first facing the start."""
    angles = np.pi + np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack((np.cos(angles), np.sin(angles)), axis=1) + GOAL


def test_without_a_route_round_every_box_the_pushable_ones_are_pushed():
    # A ring of hard disks round the goal (neighbours 0.39 m apart, radius 0.25: closed), but
    # the one facing the start is pushable (index 0).
    centres = _ring()
    hard = tuple(range(1, len(centres)))
    detour = _detour(radii=[0.25] * len(centres), stall_time_s=0.1, clearance=0.05)
    _, subgoal = _stall(detour, np.array([0.5, 0.0]), hard, centres)
    assert detour.report().routed_round == hard
    np.testing.assert_allclose(subgoal, GOAL)  # straight through the pushable box


def test_no_route_holds_the_plan_and_reports_blocked():
    detour = _detour(radii=[0.25] * 16, stall_time_s=0.1, clearance=0.05)
    position = np.array([0.5, 0.0])
    t, out = _stall(detour, position, tuple(range(16)), _ring())
    np.testing.assert_allclose(out, position)
    report = detour.report()
    assert report.blocked and report.blocked_since_s == pytest.approx(t - 0.005)
    assert report.waypoints == ()


def test_config_ranges_name_the_key():
    with pytest.raises(ValueError, match=r"controller\.route\.clearance"):
        RouteConfig(clearance=-1.0)
    with pytest.raises(ValueError, match=r"controller\.route\.replan_hz"):
        RouteConfig(replan_hz=0.0)
