"""Scenario texts and helpers shared by the test_scenario_* files and the one-box runs."""

from pathlib import Path

import pytest

from safewalk.scenario import ScenarioError, load_scenario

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


def one_box(duration_s: float, goal: tuple[float, float], position: tuple[float, float],
            mass_kg: float, friction: float) -> str:
    """A scenario starting at the origin with one 0.3 m cube named "box"."""
    return f"""
name = "one_box"
duration_s = {duration_s}
start = [0.0, 0.0]
goal = [{goal[0]}, {goal[1]}]
[[obstacles]]
name = "box"
position = [{position[0]}, {position[1]}]
size = [0.3, 0.3, 0.3]
mass_kg = {mass_kg}
friction = {friction}
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def error_of(name_or_path: str, overrides=()) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(name_or_path, overrides)
    return info.value


def _toml_dict(text):
    import tomllib

    return tomllib.loads(text)
