"""The ``[randomize]`` table: read by the scenario loader, its errors worded and placed alike."""

import math
from importlib import resources

import pytest

from safewalk.cli import main
from safewalk.scenario import Randomization, ScenarioError, load_sweep_scenario


def one_error_line(capsys, code, argv):
    assert main(argv) == code
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("safewalk: error: "), lines
    return lines[0]


def scenario_file(tmp_path, table):
    paper = resources.files("safewalk").joinpath("scenarios/paper.toml").read_text()
    path = tmp_path / "swept.toml"
    path.write_text(paper + "\n[randomize]\n" + table)
    return path


def test_randomize_table_is_read(tmp_path):
    path = scenario_file(tmp_path, "mass_kg = [5, 20]\nshuffle_positions = false\n")
    scenario, spec = load_sweep_scenario(str(path), ["randomize.friction=[0.4,0.5]",
                                                     "duration_s=3"])
    assert spec == Randomization(mass_kg=(5.0, 20.0), shuffle_positions=False,
                                 friction=(0.4, 0.5))
    assert scenario.duration_s == 3.0 and scenario.source == str(path)
    assert load_sweep_scenario("paper")[1] == Randomization()


@pytest.mark.parametrize(("table", "sets", "expected"), [
    ("mas_kg = [5, 20]\n", [], r"swept.toml:\d+: randomize.mas_kg: unknown key; did you mean "
                               "'mass_kg'"),
    ("mass_kg = 5\n", [], r"swept.toml:\d+: randomize.mass_kg: expected an array, got 5 "
                          r"\(an integer\)"),
    ("mass_kg = [20, 5]\n", [], r"randomize.mass_kg: expected low <= high"),
    ("friction = [0.3, 3.0]\n", [], r"randomize.friction: must have each entry a value in "
                                    r"\[0, 2\]"),
    ("shuffle_positions = 1\n", [], r"randomize.shuffle_positions: expected a boolean"),
    ("min_mass_ratio = 20\n", [], r"randomize.min_mass_ratio: expected a ratio below"),
    ("", ["randomize.yaw_jiter_deg=3"], r"swept.toml: randomize.yaw_jiter_deg: unknown key; "
                                        r"did you mean 'yaw_jitter_deg'\? \(from --set "
                                        r"randomize.yaw_jiter_deg=3\)"),
    ("push_probability = 0.5\n", ["duration_s=5"], r"randomize.push_start_s: pushes may start"),
])
def test_bad_randomize_values_name_the_key(tmp_path, table, sets, expected):
    path = scenario_file(tmp_path, table)
    with pytest.raises(ScenarioError, match=expected):
        load_sweep_scenario(str(path), sets)


def test_bad_randomize_key_on_the_command_line(capsys, tmp_path):
    line = one_error_line(capsys, 2, ["sweep", "paper", "--n", "2", "--method", "baseline",
                                      "--out", str(tmp_path), "--set", "randomize.mas_kg=[1,2]"])
    assert "did you mean 'mass_kg'" in line
    line = one_error_line(capsys, 2, ["sweep", "paper", "--n", "2", "--method", "baseline",
                                      "--out", str(tmp_path), "--ray-address", "auto"])
    assert "--backend ray" in line


def test_the_same_mistake_reads_the_same_in_the_scenario_and_in_randomize(tmp_path):
    path = scenario_file(tmp_path, 'mass_kg = "x"\n')
    with pytest.raises(ScenarioError) as in_randomize:
        load_sweep_scenario(str(path))
    lines = path.read_text().splitlines()
    assert lines[in_randomize.value.line - 1] == 'mass_kg = "x"'
    path.write_text(path.read_text().replace('mass_kg = "x"', "").replace(
        "goal = [3.2, 0.0]", 'goal = "x"'))
    with pytest.raises(ScenarioError) as in_scenario:
        load_sweep_scenario(str(path))
    assert in_randomize.value.message == in_scenario.value.message == (
        "expected an array, got 'x' (a string)")
    assert path.read_text().splitlines()[in_scenario.value.line - 1].startswith('goal = "x"')


def test_a_check_against_the_scenario_names_the_set_that_caused_it():
    with pytest.raises(ScenarioError) as info:
        load_sweep_scenario("paper", ["randomize.push_probability=1", "duration_s=3"])
    assert info.value.key == "randomize.push_start_s" and info.value.source == "builtin:paper"
    assert "(from --set randomize.push_probability=1)" in str(info.value)
    assert "(from --set duration_s=3)" in str(info.value)


@pytest.mark.parametrize(("fields", "key", "message"), [
    ({"friction": (0.3, 3.0)}, "friction", "must have each entry a value in [0, 2]"),
    ({"mass_kg": (0.0, 5.0)}, "mass_kg", "must have each entry a value in (0, 1000] kg"),
    ({"min_mass_ratio": math.inf}, "min_mass_ratio", "must have a value in [1, inf]"),
    ({"push_probability": math.nan}, "push_probability", "must have a value in [0, 1]"),
    ({"noise_level": (0.5, 0.2)}, "noise_level", "expected low <= high"),
    ({"push_start_s": (1.0, 2.0, 3.0)}, "push_start_s", "expected [low, high]"),
])
def test_a_randomization_built_in_python_is_checked_too(fields, key, message):
    with pytest.raises(ScenarioError) as info:
        Randomization(**fields)
    assert info.value.key == key and info.value.message.startswith(message)
