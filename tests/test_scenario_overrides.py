"""``--set KEY=VALUE``: dotted keys, items by name or index, errors naming the override."""

import pytest

from safewalk.scenario import (
    load_scenario,
)
from scenario_files import error_of


def test_override_top_level_values():
    s = load_scenario("flat", ["goal=[2.0,1.5]", "duration_s=10", "name=foo", "start_yaw=0.5"])
    assert (s.goal, s.duration_s, s.name, s.start_yaw) == ((2.0, 1.5), 10.0, "foo", 0.5)


def test_override_controller_creates_tables():
    s = load_scenario("flat", ["controller.hlip.t_ssp=0.3", "perception.position_noise_m=0.02"])
    assert s.controller.hlip.t_ssp == 0.3 and s.perception.position_noise_m == 0.02


def test_override_obstacle_by_name_and_index():
    s = load_scenario("paper", ["obstacles.heavy.mass_kg=20", "obstacles.1.friction=0.4"])
    boxes = {o.name: o for o in s.obstacles}
    assert boxes["heavy"].mass_kg == 20.0 and boxes["light"].friction == 0.4


def test_override_swaps_paper_sides():
    s = load_scenario("paper", ["obstacles.heavy.position=[1.0,0.4]",
                                "obstacles.light.position=[1.0,-0.4]"])
    boxes = {o.name: o for o in s.obstacles}
    assert boxes["heavy"].position == (1.0, 0.4) and boxes["light"].position == (1.0, -0.4)


def test_override_later_wins_and_replaces_obstacles():
    s = load_scenario("paper", ["goal=[1.0,2.0]", "goal=[2.0,1.0]", "obstacles=[]"])
    assert s.goal == (2.0, 1.0) and s.obstacles == ()


def test_override_errors_name_the_override():
    err = error_of("paper", ["obstacles.heavy.size=[0.3,0,0.3]"])
    assert err.key == "obstacles[heavy].size"
    assert "--set obstacles.heavy.size=[0.3,0,0.3]" in str(err) and err.line is None
    err = error_of("paper", ["goal=[1.0,-0.4]"])  # inside the heavy box
    assert "--set goal=[1.0,-0.4]" in str(err)


def test_override_unknown_obstacle():
    err = error_of("paper", ["obstacles.medium.mass_kg=3"])
    assert "medium" in str(err) and "heavy" in str(err) and err.source == "--set"
    assert "did you mean" not in str(err)  # nothing is close to "medium"


def test_override_misspelt_obstacle_suggests_the_name():
    err = error_of("paper", ["obstacles.hevy.mass_kg=20"])
    assert str(err) == ("--set: 'obstacles.hevy.mass_kg=20': no item 'hevy' in obstacles "
                        "(names: heavy, light); did you mean 'heavy'?")


@pytest.mark.parametrize("text", ["goal", "=3", "goal..x=1", "goal.x=1"])
def test_malformed_override(text):
    err = error_of("flat", [text])
    assert err.source == "--set"


def test_override_unknown_key_hint():
    err = error_of("flat", ["controller.hlip.tssp=0.3"])
    assert "did you mean 't_ssp'" in str(err)
