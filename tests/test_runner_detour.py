"""Closed-loop detours and safe stops in MuJoCo: boxes held hard, on the open floor and walled in.

Probing is off and the safety filter is ``hard`` (every box one hard level), so both boxes are
held from the start and the runs stay short; the route layer's own logic is tested in
``test_detour.py`` and ``test_route.py``.
"""

import pytest

from safewalk.runner import Episode
from safewalk.scenario import load_scenario

HELD = ["controller.safety.filter=\"hard\"", "obstacles.heavy.position=[0.9,-0.4]",
        "obstacles.light.position=[0.9,0.4]"]


@pytest.fixture(scope="module")
def walled_in():
    scenario = load_scenario("corridor", [*HELD, "duration_s=12.0",
                                          "walls.left.end=[3.0,0.9]",
                                          "walls.right.end=[3.0,-0.9]", "goal=[2.2,0.0]"])
    return Episode(scenario, method="cbf", probing=False).run()


@pytest.fixture(scope="module")
def open_floor():
    scenario = load_scenario("paper", [*HELD, "duration_s=30.0", "goal=[2.2,0.0]",
                                       "stop_after_goal_s=0.5"])
    return Episode(scenario, method="cbf", probing=False).run()


def test_walled_in_behind_boxes_not_to_push_the_robot_stops_blocked(walled_in):
    summary = walled_in
    assert summary["status"] == "blocked", summary["status_detail"]
    assert summary["sim_time_s"] == pytest.approx(12.0)  # it stood to the end
    route = summary["route"]
    assert route["blocked"] and route["trigger"] == "stall"
    assert set(route["held_hard"]) == {"heavy", "light"}
    detail = summary["status_detail"]
    assert detail.startswith("blocked") and "walls left, right, back" in detail
    assert "'heavy'" in detail and "'light'" in detail
    # Every barrier positive and nothing pushed: a safe standoff.
    assert min(summary["min_h"].values()) > 0.0
    assert max(summary["obstacle_displacement_m"].values()) < 0.02


def test_walls_carry_their_barriers_and_clearances_by_name(walled_in):
    for key in ("min_h", "min_h_planner", "min_clearance_m"):
        assert {"left", "right", "back"} <= set(walled_in[key]), key
    # The robot walked toward the boxes, away from the back wall: its clearance grew.
    assert walled_in["min_clearance_m"]["back"] > 0.0


def test_on_the_open_floor_boxes_not_to_push_are_passed_round(open_floor):
    summary = open_floor
    assert summary["status"] == "reached", summary["status_detail"]
    assert summary["route"]["trigger"] == "shut"  # both held: the way is shut from the start
    assert len(summary["route"]["waypoints"]) >= 1
    assert min(summary["min_h"].values()) > 0.0
    assert max(summary["obstacle_displacement_m"].values()) < 0.05
