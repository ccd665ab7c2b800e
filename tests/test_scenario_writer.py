"""Output: the resolved scenario as a dict and as TOML, both loading back equal."""

import json

from safewalk.scenario import (
    builtin_names,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
    scenario_to_toml,
)
from scenario_files import _toml_dict, write


def test_every_builtin_round_trips():
    for name in builtin_names():
        s = load_scenario(name)
        assert scenario_from_dict(_toml_dict(scenario_to_toml(s))) == s


def _rich_scenario():
    return load_scenario("paper", [
        "pushes=[{start_s=4.0,duration_s=0.2,force_n=[0.0,60.0,0.0]}]",
        "perception.velocity_noise_mps=0.05", "obstacles.light.yaw=0.3",
        "controller.hlip.t_ssp=0.3", "controller.gains.stance_kp=[1,2,3,4,5]", "start_yaw=0.1",
    ])


def test_toml_round_trip(tmp_path):
    s = _rich_scenario()
    text = scenario_to_toml(s)
    assert "[[obstacles]]" in text and "t_ssp = 0.3" in text and "lqr_r = 4.0" in text
    back = load_scenario(write(tmp_path, text))
    assert back == s and back.source != s.source


def test_dict_round_trip_through_json():
    s = _rich_scenario()
    data = json.loads(json.dumps(scenario_to_dict(s)))
    assert data["source"] == "builtin:paper"
    data.pop("source")
    assert scenario_from_dict(data) == s
