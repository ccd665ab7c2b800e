import dataclasses
import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.config import ControllerConfig, HlipConfig
from safewalk.scenario import (
    ROBOT_RADIUS_M,
    Obstacle,
    Perception,
    Push,
    Scenario,
    ScenarioError,
    builtin_names,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
    scenario_to_toml,
)

BASE = """\
name = "t"
duration_s = 10.0
start = [0.0, 0.0]
goal = [3.0, 0.0]
"""

BOX = """
[[obstacles]]
name = "{name}"
position = {position}
size = [0.3, 0.3, 0.3]
mass_kg = 5.0
friction = 0.5
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def error_of(name_or_path: str, overrides=()) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(name_or_path, overrides)
    return info.value


# --- built-ins -------------------------------------------------------------------------------


def test_builtin_names():
    assert {"flat", "paper", "step_in_place"} <= set(builtin_names())


def test_flat():
    s = load_scenario("flat")
    assert (s.name, s.duration_s, s.start, s.goal, s.obstacles) == (
        "flat", 20.0, (0.0, 0.0), (3.2, 0.0), ())
    assert s.source == "builtin:flat"
    assert s.controller == ControllerConfig()


def test_paper():
    s = load_scenario("paper")
    assert s.duration_s == 45.0 and s.goal == (3.2, 0.0)
    boxes = {o.name: o for o in s.obstacles}
    assert boxes["heavy"] == Obstacle("heavy", (1.0, -0.4), (0.3, 0.3, 0.3), 15.0, 0.5)
    assert boxes["light"] == Obstacle("light", (1.0, 0.4), (0.3, 0.3, 0.3), 5.0, 0.5)


def test_step_in_place_goal_is_start():
    s = load_scenario("step_in_place")
    assert s.goal == s.start and s.duration_s == 60.0


def test_every_builtin_round_trips():
    for name in builtin_names():
        s = load_scenario(name)
        assert scenario_from_dict(_toml_dict(scenario_to_toml(s))) == s


def _toml_dict(text):
    import tomllib

    return tomllib.loads(text)


# --- sources ---------------------------------------------------------------------------------


def test_unknown_name_lists_builtins():
    err = error_of("nosuch")
    assert "nosuch" in str(err) and "flat" in str(err) and "paper" in str(err)


def test_missing_file_names_path(tmp_path):
    path = str(tmp_path / "missing.toml")
    err = error_of(path)
    assert path in str(err) and "not found" in str(err)


def test_directory_is_not_a_file(tmp_path):
    sub = tmp_path / "d.toml"
    sub.mkdir()
    assert "directory" in str(error_of(str(sub)))


def test_toml_syntax_error_has_file_and_line(tmp_path):
    path = write(tmp_path, BASE + "goal = [1.0,\nbad\n")
    err = error_of(path)
    assert err.source == path and err.line is not None and err.line >= 5
    assert str(err).startswith(f"{path}:{err.line}: invalid TOML")


def test_error_survives_pickling(tmp_path):
    import pickle

    err = error_of(write(tmp_path, BASE + "duraton = 3.0\n"))
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.key, back.line, back.source) == (str(err), err.key, 5, err.source)


def test_file_scenario_source(tmp_path):
    path = write(tmp_path, BASE)
    s = load_scenario(path)
    assert s.source == path and s.name == "t"


# --- validation ------------------------------------------------------------------------------


def test_unknown_key_with_hint_and_line(tmp_path):
    path = write(tmp_path, BASE + "duraton = 3.0\n")
    err = error_of(path)
    assert err.key == "duraton" and err.line == 5
    assert "did you mean 'duration_s'" in str(err)


def test_unknown_key_without_close_match_lists_keys(tmp_path):
    err = error_of(write(tmp_path, BASE + "zzzz = 1\n"))
    assert "expected one of" in str(err) and "goal" in str(err)


def test_missing_required_key(tmp_path):
    err = error_of(write(tmp_path, 'name = "t"\nduration_s = 1.0\nstart = [0.0, 0.0]\n'))
    assert err.key == "goal" and "missing" in err.message


@pytest.mark.parametrize("value", ["-1.0", "0.0", "nan", "inf", "1e9", '"ten"', "true"])
def test_bad_duration(tmp_path, value):
    text = BASE.replace("duration_s = 10.0", f"duration_s = {value}")
    err = error_of(write(tmp_path, text))
    assert err.key == "duration_s" and err.line == 2


def test_int_duration_is_coerced(tmp_path):
    s = load_scenario(write(tmp_path, BASE.replace("10.0", "10")))
    assert s.duration_s == 10.0 and isinstance(s.duration_s, float)


@pytest.mark.parametrize(
    ("value", "key"),
    [("[1.0]", "goal"), ("[1.0, 2.0, 3.0]", "goal"), ("[1.0, nan]", "goal[1]"),
     ("[inf, 0.0]", "goal[0]"), ('["a", 0.0]', "goal[0]"), ("3.0", "goal"),
     ("[1e6, 0.0]", "goal"), ("[true, 0.0]", "goal[0]")],
)
def test_goal_must_be_two_finite_numbers(tmp_path, value, key):
    err = error_of(write(tmp_path, BASE.replace("goal = [3.0, 0.0]", f"goal = {value}")))
    assert err.key == key and err.line == 4


@pytest.mark.parametrize(
    ("field", "value", "expect"),
    [("size", "[0.3, 0.0, 0.3]", "edge lengths"), ("size", "[0.3, -0.3, 0.3]", "edge lengths"),
     ("size", "[0.3, 0.3]", "3 numbers"), ("mass_kg", "0.0", "mass"), ("mass_kg", "-5.0", "mass"),
     ("friction", "2.5", "friction"), ("friction", "-0.1", "friction"),
     ("yaw", "nan", "finite")],
)
def test_bad_obstacle_values_name_obstacle_and_key(tmp_path, field, value, expect):
    text = BASE + BOX.format(name="box", position="[1.0, 0.5]")
    if field == "yaw":
        text += f"yaw = {value}\n"
    else:
        text = "\n".join(
            f"{field} = {value}" if line.startswith(f"{field} =") else line
            for line in text.splitlines()
        )
    err = error_of(write(tmp_path, text))
    assert err.key.startswith(f"obstacles[box].{field}")
    assert expect in err.message
    assert err.line is not None


def test_obstacle_friction_bounds_inclusive(tmp_path):
    text = BASE + BOX.format(name="box", position="[1.0, 0.5]")
    for mu in ("0.0", "2.0"):
        s = load_scenario(write(tmp_path, text.replace("friction = 0.5", f"friction = {mu}")))
        assert s.obstacles[0].friction == float(mu)


def test_duplicate_obstacle_name(tmp_path):
    text = BASE + BOX.format(name="a", position="[1.0, 0.5]") + BOX.format(
        name="a", position="[1.0, -0.5]")
    err = error_of(write(tmp_path, text))
    assert err.key == "obstacles[a].name" and "duplicate" in err.message
    assert err.line == 14  # the second box's name line


@pytest.mark.parametrize("name", ["", "has space", "1st", "a.b"])
def test_bad_obstacle_name(tmp_path, name):
    err = error_of(write(tmp_path, BASE + BOX.format(name=name, position="[1.0, 0.5]")))
    assert err.key.endswith(".name")


def test_overlapping_boxes(tmp_path):
    text = BASE + BOX.format(name="a", position="[1.0, 0.5]") + BOX.format(
        name="b", position="[1.2, 0.6]")
    err = error_of(write(tmp_path, text))
    assert err.key == "obstacles[b].position" and "obstacles[a]" in err.message


def test_touching_boxes_are_allowed(tmp_path):
    text = BASE + BOX.format(name="a", position="[1.0, 0.5]") + BOX.format(
        name="b", position="[1.3, 0.5]")
    assert len(load_scenario(write(tmp_path, text)).obstacles) == 2


def test_overlap_is_exact_for_yawed_boxes():
    # Diamonds (yaw 45°) 0.4 m apart overlap: each reaches 0.15·√2 = 0.212 m along x.
    a = Obstacle("a", (1.0, 1.0), (0.3, 0.3, 0.3), 5.0, 0.5, yaw=math.pi / 4)
    b = dataclasses.replace(a, name="b", position=(1.4, 1.0))
    with pytest.raises(ScenarioError, match="overlaps"):
        Scenario("t", 5.0, (0.0, 0.0), (3.0, 0.0), obstacles=(a, b))
    # A diamond's vertex at x = 1.212 against an axis-aligned face at x = 1.25: no contact,
    # although the footprint circles (radius 0.212 each) would overlap.
    c = dataclasses.replace(b, yaw=0.0)
    assert len(Scenario("t", 5.0, (0.0, 0.0), (3.0, 0.0), obstacles=(a, c)).obstacles) == 2


def test_box_overlapping_start(tmp_path):
    # Near face at x = 0.49 - 0.15 = 0.34 < 0.35 m from the start.
    err = error_of(write(tmp_path, BASE + BOX.format(name="near", position="[0.49, 0.0]")))
    assert err.key == "obstacles[near].position" and "start" in err.message
    # Near face exactly at the robot radius: allowed.
    ok = BASE + BOX.format(name="near", position=f"[{ROBOT_RADIUS_M + 0.15}, 0.0]")
    assert load_scenario(write(tmp_path, ok)).obstacles[0].name == "near"


def test_box_overlapping_start_diagonally():
    # Corner at (0.25, 0.25): distance 0.354 > 0.35, so allowed; 1 cm closer is not.
    box = Obstacle("c", (0.4, 0.4), (0.3, 0.3, 0.3), 5.0, 0.5)
    Scenario("t", 5.0, (0.0, 0.0), (3.0, 0.0), obstacles=(box,))
    with pytest.raises(ScenarioError, match="start"):
        Scenario("t", 5.0, (0.0, 0.0), (3.0, 0.0),
                 obstacles=(dataclasses.replace(box, position=(0.39, 0.39)),))


def test_goal_inside_box(tmp_path):
    text = BASE.replace("goal = [3.0, 0.0]", "goal = [1.05, 0.55]")
    err = error_of(write(tmp_path, text + BOX.format(name="b", position="[1.0, 0.5]")))
    assert err.key == "obstacles[b].position" and "goal" in err.message


@pytest.mark.parametrize(
    ("line", "key"),
    [("start_s = -1.0", "pushes[0].start_s"), ("duration_s = 0.0", "pushes[0].duration_s"),
     ("force_n = [0.0, nan, 0.0]", "pushes[0].force_n[1]"),
     ("force_n = [0.0, 60.0]", "pushes[0].force_n"), ("start_s = 10.0", "pushes[0].start_s"),
     ("force_n = [1e5, 0.0, 0.0]", "pushes[0].force_n")],
)
def test_bad_push(tmp_path, line, key):
    fields = {"start_s": "4.0", "duration_s": "0.2", "force_n": "[0.0, 60.0, 0.0]"}
    name = line.split(" = ")[0]
    body = "\n".join(line if k == name else f"{k} = {v}" for k, v in fields.items())
    err = error_of(write(tmp_path, BASE + "[[pushes]]\n" + body + "\n"))
    assert err.key == key


def test_pushes_and_perception(tmp_path):
    text = BASE + """
[[pushes]]
start_s = 4.0
duration_s = 0.2
force_n = [0.0, 60.0, 0.0]

[perception]
position_noise_m = 0.01
"""
    s = load_scenario(write(tmp_path, text))
    assert s.pushes == (Push(4.0, 0.2, (0.0, 60.0, 0.0)),)
    assert s.perception == Perception(position_noise_m=0.01)


def test_negative_perception_noise(tmp_path):
    err = error_of(write(tmp_path, BASE + "[perception]\nyaw_noise_rad = -0.1\n"))
    assert err.key == "perception.yaw_noise_rad" and err.line == 6


# --- controller table ------------------------------------------------------------------------


def test_controller_values_and_coercion(tmp_path):
    text = BASE + "[controller.hlip]\nt_ssp = 0.3\nlqr_q = [1, 2]\n[controller.gains]\n" \
        "swing_kp = [1, 2, 3, 4, 5]\n"
    c = load_scenario(write(tmp_path, text)).controller
    assert c.hlip == dataclasses.replace(HlipConfig(), t_ssp=0.3, lqr_q=(1.0, 2.0))
    assert c.gains.swing_kp == (1.0, 2.0, 3.0, 4.0, 5.0)
    assert all(isinstance(v, float) for v in c.gains.swing_kp)


def test_controller_unknown_key_hint(tmp_path):
    err = error_of(write(tmp_path, BASE + "[controller.hlip]\ntssp = 0.3\n"))
    assert err.key == "controller.hlip.tssp" and "did you mean 't_ssp'" in err.message
    assert err.line == 6


def test_controller_unknown_table_hint(tmp_path):
    err = error_of(write(tmp_path, BASE + "[controller.hlp]\nt_ssp = 0.3\n"))
    assert err.key == "controller.hlp" and "did you mean 'hlip'" in err.message


@pytest.mark.parametrize(
    ("line", "key", "expect"),
    [("hlip.t_ssp = -0.3", "controller.hlip.t_ssp", "a value in (0, 2] s, got -0.3"),
     ("hlip.z0 = 1e300", "controller.hlip.z0", "a value in (0, 2] m"),
     ('hlip.t_ssp = "fast"', "controller.hlip.t_ssp", "number"),
     ("hlip.t_ssp = true", "controller.hlip.t_ssp", "number"),
     ("hlip.t_ssp = nan", "controller.hlip.t_ssp", "finite"),
     ("hlip.lqr_q = [1.0]", "controller.hlip.lqr_q", "2 numbers"),
     ("gains.swing_kp = [1.0, 2.0]", "controller.gains.swing_kp", "5 values"),
     ("gains.swing_kp = [1.0, 2.0, 3.0, 4.0, -5.0]", "controller.gains.swing_kp",
      "each entry a value in [0, 100000] N·m/rad"),
     ("rates.planner_hz = 700.0", "controller.rates.planner_hz", "divide"),
     ("hlip = 3", "controller.hlip", "table")],
)
def test_controller_bad_values(tmp_path, line, key, expect):
    err = error_of(write(tmp_path, BASE + "[controller]\n" + line + "\n"))
    assert err.key == key and expect in err.message
    assert err.line == 6


# --- overrides -------------------------------------------------------------------------------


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


@pytest.mark.parametrize("text", ["goal", "=3", "goal..x=1", "goal.x=1"])
def test_malformed_override(text):
    err = error_of("flat", [text])
    assert err.source == "--set"


def test_override_unknown_key_hint():
    err = error_of("flat", ["controller.hlip.tssp=0.3"])
    assert "did you mean 't_ssp'" in str(err)


def test_load_does_not_share_state_between_calls():
    load_scenario("paper", ["obstacles.heavy.mass_kg=20"])
    assert {o.name: o.mass_kg for o in load_scenario("paper").obstacles}["heavy"] == 15.0


# --- serialisation ---------------------------------------------------------------------------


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


def test_scenario_from_dict_does_not_modify_input():
    data = {"name": "d", "duration_s": 5, "start": [0, 0], "goal": [1, 0]}
    s = scenario_from_dict(data, overrides=["goal=[2.0,0.0]"])
    assert s.goal == (2.0, 0.0) and data["goal"] == [1, 0]


# --- property: malformed files give a ScenarioError, nothing else ------------------------------

_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=3),
    max_leaves=8,
)
_keys = st.sampled_from([
    "name", "duration_s", "start", "goal", "start_yaw", "obstacles", "pushes", "perception",
    "controller", "controller.hlip", "controller.hlip.t_ssp", "controller.gains.swing_kp",
    "obstacles.heavy.size", "obstacles.heavy.position", "obstacles.light.mass_kg",
    "obstacles.heavy", "perception.yaw_noise_rad", "nonsense",
])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_keys, _values), min_size=1, max_size=3))
def test_random_values_only_raise_scenario_error(changes):
    data = _toml_dict(scenario_to_toml(load_scenario("paper")))
    for key, value in changes:
        parts = key.split(".")
        node = data
        for part in parts[:-1]:
            if isinstance(node, list):
                node = next((o for o in node if isinstance(o, dict) and o.get("name") == part),
                            {})
            elif isinstance(node, dict):
                node = node.setdefault(part, {})
        if isinstance(node, dict):
            node[parts[-1]] = value
    try:
        s = scenario_from_dict(data)
    except ScenarioError as err:
        assert str(err) and "\n" not in str(err)
    else:
        assert isinstance(s, Scenario)


@pytest.mark.parametrize(("value", "message"), [
    ('["heavy", "ligth"]', "unknown obstacle 'ligth'.*did you mean 'light'"),
    ('["heavy", "heavy"]', "twice"),
    ('["heavy"]', "missing light"),
])
def test_fixed_safety_priority_must_name_every_obstacle_once(value, message):
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario("paper", [f"controller.safety.priority={value}"])
    assert "controller.safety.priority" in str(err.value)


def test_fixed_safety_priority_loads():
    s = load_scenario("paper", ['controller.safety.priority=["light", "heavy"]'])
    assert s.controller.safety.priority == ("light", "heavy")


def test_stop_after_goal_must_be_positive():
    with pytest.raises(ScenarioError, match="stop_after_goal_s"):
        load_scenario("flat", ["stop_after_goal_s=0"])
