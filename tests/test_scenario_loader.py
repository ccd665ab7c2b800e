"""Loading: built-in names and files, sources and their errors, no shared state."""

from safewalk.config import ControllerConfig
from safewalk.scenario import (
    Obstacle,
    builtin_names,
    load_scenario,
    scenario_from_dict,
)
from scenario_files import BASE, error_of, write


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


def test_file_scenario_source(tmp_path):
    path = write(tmp_path, BASE)
    s = load_scenario(path)
    assert s.source == path and s.name == "t"


def test_load_does_not_share_state_between_calls():
    load_scenario("paper", ["obstacles.heavy.mass_kg=20"])
    assert {o.name: o.mass_kg for o in load_scenario("paper").obstacles}["heavy"] == 15.0


def test_scenario_from_dict_does_not_modify_input():
    data = {"name": "d", "duration_s": 5, "start": [0, 0], "goal": [1, 0]}
    s = scenario_from_dict(data, overrides=["goal=[2.0,0.0]"])
    assert s.goal == (2.0, 0.0) and data["goal"] == [1, 0]
