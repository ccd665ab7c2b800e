"""The typed binder: unknown and missing keys, types, coercion, declared ranges."""

import dataclasses
import math
from typing import Literal

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.config import HlipConfig
from safewalk.ranges import Range
from safewalk.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from safewalk.scenario.binder import build, check_ranges, describe
from scenario_files import BASE, _toml_dict, error_of, write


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


def test_int_duration_is_coerced(tmp_path):
    s = load_scenario(write(tmp_path, BASE.replace("10.0", "10")))
    assert s.duration_s == 10.0 and isinstance(s.duration_s, float)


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
     ("rates.behaviour_hz = 300.0", "controller.rates.behaviour_hz", "divide"),
     ("hlip = 3", "controller.hlip", "table")],
)
def test_controller_bad_values(tmp_path, line, key, expect):
    err = error_of(write(tmp_path, BASE + "[controller]\n" + line + "\n"))
    assert err.key == key and expect in err.message
    assert err.line == 6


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


# --- the binder on its own, with a dataclass of the test's ------------------------------------


@dataclasses.dataclass(frozen=True)
class _Inner:
    gain: float = 1.0


@dataclasses.dataclass(frozen=True)
class _Table:
    mode: Literal["a", "b"]
    pair: tuple[float, float] = (0.0, 1.0)
    limit: float | None = None
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    count: int = 3

    def __post_init__(self):
        check_ranges(self, {"pair": Range(0.0, 10.0, "m"), "count": Range(1, 5)})


def test_build_binds_any_dataclass_with_its_types():
    table = build(_Table, {"mode": "b", "pair": [1, 2], "limit": 3, "inner": {"gain": 2}}, ())
    assert table == _Table("b", (1.0, 2.0), 3.0, _Inner(2.0))
    assert isinstance(table.pair[0], float) and isinstance(table.limit, float)


@pytest.mark.parametrize(("raw", "key", "message"), [
    ({"mode": "c"}, "t.mode", "expected one of 'a', 'b', got 'c' (a string)"),
    ({"mode": "a", "pair": 2}, "t.pair", "expected an array, got 2 (an integer)"),
    ({"mode": "a", "pair": [1.0]}, "t.pair",
     "expected an array of 2 numbers, got [1.0] (an array)"),
    ({"mode": "a", "inner": {"gian": 1.0}}, "t.inner.gian", "unknown key; did you mean 'gain'?"),
    ({"mode": "a", "count": 2.0}, "t.count", "expected an integer, got 2.0 (a number)"),
    ({"pair": [0.0, 1.0]}, "t.mode", "missing required key"),
    ({"mode": "a", "pair": [1.0, 11.0]}, "t.pair",
     "must have each entry a value in [0, 10] m, got (1.0, 11.0)"),
    ({"mode": "a", "count": 0}, "t.count", "must have a value in [1, 5], got 0"),
])
def test_build_errors_are_at_the_key_below_the_table(raw, key, message):
    with pytest.raises(ScenarioError) as info:
        build(_Table, raw, ("t",))
    assert info.value.key == key and info.value.message == message


def test_check_ranges_rejects_non_finite_values_even_without_an_upper_limit():
    @dataclasses.dataclass(frozen=True)
    class Ratio:
        value: float

    check_ranges(Ratio(1e300), {"value": Range(1.0, math.inf)})
    for value in (math.inf, math.nan, 0.5):
        with pytest.raises(ScenarioError, match=r"must have a value in \[1, inf\]"):
            check_ranges(Ratio(value), {"value": Range(1.0, math.inf)})


def test_describe_shortens_long_values_and_spells_booleans_as_toml():
    assert describe(True) == "true (a boolean)"
    assert describe("x" * 100) == "'" + "x" * 56 + "... (a string)"
    assert describe([1]) == "[1] (an array)"
