"""The schema's own checks: values, box geometry, pushes, perception, priority."""

import dataclasses
import math

import pytest

from safewalk.scenario import (
    ROBOT_RADIUS_M,
    Obstacle,
    Perception,
    Push,
    Scenario,
    ScenarioError,
    Wall,
    load_scenario,
)
from scenario_files import BASE, BOX, error_of, write


@pytest.mark.parametrize("value", ["-1.0", "0.0", "nan", "inf", "1e9", '"ten"', "true"])
def test_bad_duration(tmp_path, value):
    text = BASE.replace("duration_s = 10.0", f"duration_s = {value}")
    err = error_of(write(tmp_path, text))
    assert err.key == "duration_s" and err.line == 2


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


WALL = """
[[walls]]
name = "{name}"
start = {start}
end = {end}
"""


def test_walls_load_with_their_defaults(tmp_path):
    text = BASE + WALL.format(name="left", start="[-0.5, 0.9]", end="[4.0, 0.9]")
    wall = load_scenario(write(tmp_path, text)).walls[0]
    assert wall == Wall("left", (-0.5, 0.9), (4.0, 0.9), 0.1, 1.0)
    assert wall.length == pytest.approx(4.5) and wall.yaw == pytest.approx(0.0)
    assert wall.position == pytest.approx((1.75, 0.9))


@pytest.mark.parametrize(
    ("extra", "key", "expect"),
    [("thickness = 0.0", "thickness", "thickness"), ("thickness = 3.0", "thickness", "thickness"),
     ("height = -1.0", "height", "height"), ("end = [-0.45, 0.9]", "end", "apart")],
)
def test_bad_wall_values_name_the_wall_and_key(tmp_path, extra, key, expect):
    text = BASE + WALL.format(name="w", start="[-0.5, 0.9]", end="[4.0, 0.9]")
    if extra.startswith("end"):
        text = text.replace("end = [4.0, 0.9]", extra)
    else:
        text += extra + "\n"
    err = error_of(write(tmp_path, text))
    assert err.key == f"walls[w].{key}"
    assert expect in err.message


@pytest.mark.parametrize(("start", "end", "what"), [
    ("[-1.0, 0.3]", "[4.0, 0.3]", "start"),   # 0.3 − 0.05 < 0.35 from the start
    ("[2.0, -1.0]", "[2.0, 1.0]", "goal"),    # 0.2 − 0.05 < 0.35 from the goal at x = 2.2
])
def test_a_wall_may_not_pass_by_the_start_or_the_goal(tmp_path, start, end, what):
    text = BASE + WALL.format(name="w", start=start, end=end)
    if what == "goal":
        text = text.replace("goal = [3.0, 0.0]", "goal = [2.2, 0.0]")
    err = error_of(write(tmp_path, text))
    assert err.key == "walls[w].start" and what in err.message


def test_wall_names_are_unique_among_walls_and_boxes(tmp_path):
    text = (BASE + BOX.format(name="a", position="[1.0, 0.5]")
            + WALL.format(name="a", start="[-0.5, 0.9]", end="[4.0, 0.9]"))
    err = error_of(write(tmp_path, text))
    assert err.key == "walls[a].name" and "unique" in err.message


def test_a_wall_may_not_overlap_a_box(tmp_path):
    text = (BASE + BOX.format(name="a", position="[1.0, 0.8]")
            + WALL.format(name="w", start="[-0.5, 0.9]", end="[4.0, 0.9]"))
    err = error_of(write(tmp_path, text))
    assert err.key == "walls[w].start" and "obstacles[a]" in err.message
