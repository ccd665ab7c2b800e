"""The margin study's draws and scenarios (its fit is tested in test_margin.py, its runs by
``safewalk margin``)."""

import pytest

from safewalk.experiments.margin import BOX_MASS, BOX_SIZE, DURATION, draw, scenario_for
from safewalk.scenario import load_scenario


def test_draws_are_reproducible_and_within_their_ranges():
    draws = [draw(seed) for seed in range(60)]
    assert draws == [draw(seed) for seed in range(60)]
    assert len({d.box for d in draws}) == 60
    for d in draws:
        assert 1.0 <= d.box[0] <= 1.4 and abs(d.box[1]) <= 0.35
        assert abs(d.goal_y) <= 0.3 and 0.2 <= d.speed_max <= 0.5


def test_a_sample_is_the_base_scenario_with_one_box_its_goal_and_speed_limit():
    base = load_scenario("paper")
    sample = draw(5)
    scenario = scenario_for(base, sample)
    (box,) = scenario.obstacles
    assert (box.position, box.size, box.mass_kg) == (sample.box, BOX_SIZE, BOX_MASS)
    assert scenario.goal == (3.0, sample.goal_y) and scenario.duration_s == DURATION
    assert scenario.pushes == () and scenario.name == "margin"
    assert scenario.controller.navigation.speed_max == pytest.approx(sample.speed_max)
    assert scenario.controller.hlip == base.controller.hlip
