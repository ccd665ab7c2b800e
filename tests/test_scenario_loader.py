"""Loading: built-in names and files, sources and their errors, no shared state."""

import pytest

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
    assert "did you mean" not in str(err)


@pytest.mark.parametrize(("name", "meant"), [
    ("papr", "paper"), ("Paper", "paper"), ("push_lateal", "push_lateral"), ("flta", "flat"),
])
def test_misspelt_name_suggests_the_builtin(name, meant):
    assert str(error_of(name)).startswith(
        f"unknown scenario {name!r} (did you mean {meant!r}?); built-in scenarios: ")


def test_builtin_name_given_as_a_file_suggests_the_builtin(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert str(error_of("paper.toml")) == ("scenario file not found: paper.toml (did you mean "
                                           "the built-in scenario 'paper', without .toml?)")


def test_misspelt_file_suggests_the_file_beside_it(tmp_path):
    write(tmp_path, BASE, "my_walk.toml")
    missing = tmp_path / "my_wlak.toml"
    assert str(error_of(str(missing))) == (
        f"scenario file not found: {missing} (did you mean {str(tmp_path / 'my_walk.toml')!r}?)")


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


# The file: the value on line 5 is never closed; tomllib notices at line 6 or at the end.
UNCLOSED_GOAL = BASE.replace("goal = [3.0, 0.0]\n", "start_yaw = 0.0\ngoal = [3.2, 0.0\n")


@pytest.mark.parametrize(("tail", "noticed"), [
    ("[perception]\nposition_noise_m = 0.0\n", "line 6, column 1"),
    ("\n# boxes\n[[obstacles]]\n", "line 8, column 1"),
    ("", "the end of the file"),
])
def test_an_unterminated_value_is_reported_on_the_line_it_starts(tmp_path, tail, noticed):
    path = write(tmp_path, UNCLOSED_GOAL + tail)
    err = error_of(path)
    assert err.line == 5
    assert str(err) == f"{path}:5: invalid TOML: Unclosed array (noticed at {noticed})"


def test_an_unterminated_value_after_a_multiline_one_names_its_own_line(tmp_path):
    text = 'name = "t"\nstart = [\n  0.0,\n  0.0,\n]\ngoal = [3.2,\n  0.0\n[perception]\n'
    err = error_of(write(tmp_path, text))
    assert err.line == 6 and "noticed at line 8, column 1" in str(err)


def test_an_error_inside_a_line_keeps_its_line_and_column(tmp_path):
    path = write(tmp_path, BASE + "extra = 5.0 x\n")
    assert str(error_of(path)) == (
        f"{path}:5: invalid TOML: Expected newline or end of document after a statement "
        "(column 13)")
    path = write(tmp_path, "@ = 1\n", "first.toml")
    assert str(error_of(path)) == f"{path}:1: invalid TOML: Invalid statement (column 1)"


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
