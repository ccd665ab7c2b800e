import math

import numpy as np
import pytest

from safewalk.config import ControllerConfig, RatesConfig, SafetyConfig
from safewalk.safety.filters import FILTERS
from safewalk.safety.planner import SafetyPlanner

RADIUS = 0.5 * math.hypot(0.3, 0.3)


def _walk(config: SafetyConfig, boxes: np.ndarray, goal=(3.2, 0.0), seconds=20.0,
          order=(0, 1)):
    """Planner alone, the robot a point that tracks it exactly (pelvis = planner state)."""
    planner = SafetyPlanner(config, [RADIUS] * len(boxes), speed_max=0.5, position_gain=1.0)
    planner.reset(np.zeros(2), np.zeros(2))
    goal = np.asarray(goal)
    h_min = np.full(len(boxes), np.inf)
    steps = []
    for k in range(round(seconds * config.rate_hz)):
        t = k / config.rate_hz
        s = min(t / 12.0, 1.0)
        reference = goal * (3 * s * s - 2 * s ** 3)
        step = planner.step(reference, planner.position, boxes, np.zeros_like(boxes), order)
        h_min = np.minimum(h_min, step.h)
        steps.append(step)
    return planner, h_min, steps


def test_free_path_tracks_the_reference_to_the_goal():
    planner, _, steps = _walk(SafetyConfig(), np.array([[1.0, 5.0], [1.0, -5.0]]))
    assert np.linalg.norm(planner.position - [3.2, 0.0]) < 0.02
    assert all(step.result.status == "ok" for step in steps)


@pytest.mark.parametrize("filter_name", ["paper", "lexicographic"])
def test_infeasible_gap_keeps_primary_and_passes_by_relaxing_secondary(filter_name):
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    config = SafetyConfig(filter=filter_name)
    planner, h_min, steps = _walk(config, boxes, order=(0, 1))
    # Sampling tolerance of the discrete-time filter on the primary [m²].
    assert h_min[0] > -1e-3
    assert h_min[1] < 0.0  # the secondary had to give way: the gap is infeasible
    assert planner.position[0] > 2.5
    assert any(step.result.status == "relaxed" for step in steps)


def test_hard_filter_stalls_in_front_of_an_infeasible_gap():
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    planner, h_min, _ = _walk(SafetyConfig(filter="hard"), boxes)
    assert np.all(h_min > -1e-3)
    assert planner.position[0] < 1.0


def test_margin_covers_extent_and_tracking():
    config = SafetyConfig(extent=0.2, tracking_margin=0.05)
    planner = SafetyPlanner(config, [RADIUS], speed_max=0.5, position_gain=1.0)
    barrier = planner.barriers(np.array([[0.0, 0.0]]))[0]
    assert math.sqrt(barrier.radius**2 + barrier.margin) == pytest.approx(RADIUS + 0.25)


@pytest.mark.parametrize(("name", "levels"), [
    ("paper", [[1], [0, 2]]), ("lexicographic", [[1], [0], [2]]), ("hard", [[1, 0, 2]]),
])
def test_each_filter_groups_the_obstacles_into_its_levels(name, levels):
    filt = FILTERS[name].from_config(SafetyConfig(filter=name))
    assert filt.levels([1, 0, 2]) == levels
    assert filt.levels([]) == []


@pytest.mark.parametrize(("name", "filtered_levels"), [
    ("paper", 2), ("lexicographic", 3), ("hard", 1),
])
def test_planner_filters_with_the_levels_its_filter_asks_for(name, filtered_levels):
    # Two obstacles; the lexicographic filter ranks a tracking level below the primary.
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    planner = SafetyPlanner(SafetyConfig(filter=name), [RADIUS] * 2, speed_max=0.5,
                            position_gain=1.0)
    planner.reset(np.zeros(2), np.zeros(2))
    step = planner.step(np.array([3.2, 0.0]), np.zeros(2), boxes, np.zeros((2, 2)), (1, 0))
    assert step.levels == tuple(tuple(level) for level in planner.filter.levels((1, 0)))
    assert len(step.result.slack) == filtered_levels


def test_planner_waits_for_a_lagging_robot():
    config = SafetyConfig(max_lead=0.3)
    planner = SafetyPlanner(config, [], speed_max=0.5, position_gain=1.0)
    planner.reset(np.zeros(2), np.zeros(2))
    for _ in range(2000):
        planner.step(np.array([3.0, 0.0]), np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)), [])
    # It comes to rest near max_lead (a double integrator overshoots a little).
    assert np.linalg.norm(planner.position) < 0.45
    assert np.linalg.norm(planner.velocity) < 1e-3


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"filter": "soft"}, "controller.safety.filter"),
    ({"weight": -1.0}, "controller.safety.weight"),
    ({"rate_hz": 0.0}, "controller.safety.rate_hz"),
    ({"k1": -1.0}, "controller.safety.k1"),
    ({"extent": -0.1}, "controller.safety.extent"),
])
def test_bad_safety_config_names_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        SafetyConfig(**kwargs)


def test_safety_rate_must_divide_the_behaviour_rate():
    with pytest.raises(ValueError, match=r"controller\.safety\.rate_hz must divide "
                                         r"controller\.rates\.behaviour_hz"):
        ControllerConfig(safety=SafetyConfig(rate_hz=300.0))
    with pytest.raises(ValueError, match=r"controller\.safety\.rate_hz"):
        ControllerConfig(rates=RatesConfig(behaviour_hz=125.0))
    ControllerConfig(rates=RatesConfig(behaviour_hz=500.0), safety=SafetyConfig(rate_hz=500.0))


def test_fixed_order_overrides_the_learnt_one():
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    planner = SafetyPlanner(SafetyConfig(), [RADIUS] * 2, speed_max=0.5, position_gain=1.0,
                            fixed_order=(1, 0))
    planner.reset(np.zeros(2), np.zeros(2))
    step = planner.step(np.array([3.2, 0.0]), np.zeros(2), boxes, np.zeros((2, 2)), (0, 1))
    assert step.levels == ((1,), (0,))


def test_forward_cap_scales_the_plan_and_keeps_the_primary_barrier():
    # The paper's gap, with the plan's speed along the heading capped at 0.05 m/s: the plan
    # moves no faster than that along x, in the direction the filter chose, and the primary
    # barrier holds as without the cap.
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    config = SafetyConfig()
    planner = SafetyPlanner(config, [RADIUS] * 2, speed_max=0.5, position_gain=1.0)
    planner.reset(np.zeros(2), np.zeros(2))
    h_min = np.inf
    for _ in range(round(10.0 * config.rate_hz)):
        step = planner.step(np.array([3.2, 0.0]), planner.position, boxes, np.zeros_like(boxes),
                            (0, 1), forward_cap=0.05)
        assert step.velocity[0] <= 0.05 + 1e-12
        h_min = min(h_min, step.h[0])
    assert h_min > -1e-3
    # The position integrates the filtered acceleration before the cap: a step's worth ahead.
    assert 0.4 < planner.position[0] < 0.52
    stopped = planner.step(np.array([3.2, 0.0]), planner.position, boxes, np.zeros_like(boxes),
                           (0, 1), forward_cap=0.0)
    assert np.allclose(stopped.velocity, 0.0)


def test_a_hard_box_joins_the_primary_level_and_the_plan_stalls():
    # Both boxes of the paper's gap hard: the plan stops in front of it, both barriers kept.
    boxes = np.array([[1.0, -0.4], [1.0, 0.4]])
    config = SafetyConfig()
    planner = SafetyPlanner(config, [RADIUS] * 2, speed_max=0.5, position_gain=1.0)
    planner.reset(np.zeros(2), np.zeros(2))
    h_min = np.full(2, np.inf)
    for _ in range(round(20.0 * config.rate_hz)):
        step = planner.step(np.array([3.2, 0.0]), planner.position, boxes,
                            np.zeros_like(boxes), (0, 1), hard=(1,))
        h_min = np.minimum(h_min, step.h)
        assert step.levels == ((0, 1),)
    assert np.all(h_min > -1e-3)
    assert planner.position[0] < 1.0
