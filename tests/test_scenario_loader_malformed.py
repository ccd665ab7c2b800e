"""Malformed scenario files and --set values, generated: every one is a clean one-line error.

Each case mutates the resolved paper scenario in one way a user could get wrong (a wrong type,
NaN, ±inf, a negative or huge number, an empty array, an unknown key, a duplicate name,
overlapping boxes, the goal inside a box), writes it as a TOML file and runs
``safewalk scenario show FILE``, which validates exactly as ``run`` does: exit code 2, one line
``safewalk: error: FILE:LINE: KEY: ...`` on stderr, nothing on stdout, no traceback.
"""

import copy
import math
import re

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safewalk.cli import main
from safewalk.scenario import load_scenario, scenario_to_dict

BASE = scenario_to_dict(load_scenario("paper"))
BASE.pop("source")
BASE["pushes"] = [{"start_s": 4.0, "duration_s": 0.2, "force_n": [0.0, 60.0, 0.0]}]
BOX_NAMES = [o["name"] for o in BASE["obstacles"]]


def leaves(node, path=()):
    """Every scalar in the scenario, array entries included, as (path, value)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from leaves(value, (*path, i))
    else:
        yield path, node


NUMBERS = [p for p, v in leaves(BASE) if isinstance(v, (int, float)) and not isinstance(v, bool)]
STRINGS = [p for p, v in leaves(BASE) if isinstance(v, str)]
FLAGS = [p for p, v in leaves(BASE) if isinstance(v, bool)]
# Keys that are lengths, masses, durations or rates: none may be negative or zero.
POSITIVE = [p for p in NUMBERS if p[-1] in ("duration_s", "mass_kg", "pd_hz", "planner_hz",
                                            "behaviour_hz", "rate_hz", "t_ssp", "z0")
            or (len(p) > 2 and p[-2] == "size")]
ARRAYS = [("goal",), ("start",), ("obstacles", 0, "position"), ("obstacles", 1, "size"),
          ("pushes", 0, "force_n"), ("controller", "hlip", "lqr_q"),
          ("controller", "gains", "stance_kp")]


def at(node, path):
    for part in path[:-1]:
        node = node[part]
    return node, path[-1]


def mutate(path, value, expect=""):
    """A mutation: (apply to the raw dict, the key path it breaks, text the error must say)."""
    def apply(raw):
        parent, key = at(raw, path)
        parent[key] = value
    return apply, path, expect


def bad_number():
    return st.one_of(
        st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300]),
        st.sampled_from(["0.5", "fast", "", "[1, 2]"]),
        st.just(True), st.just({"value": 1.0}), st.lists(st.floats(0, 1), max_size=2))


def retyped_flag():
    return st.one_of(st.integers(-2, 2), st.sampled_from(["yes", "true", ""]), st.floats(0, 1))


def typo(key):
    """A key one edit away (a letter dropped, doubled or swapped)."""
    return st.integers(0, len(key) - 1).flatmap(lambda i: st.sampled_from([
        key[:i] + key[i + 1:], key[:i] + key[i] * 2 + key[i:],
        key[:i] + key[i + 1:i + 2] + key[i:i + 1] + key[i + 2:]])).filter(lambda k: k != key)


def unknown_key():
    tables = [(), ("controller",), ("controller", "hlip"), ("controller", "safety"),
              ("perception",), ("obstacles", 0), ("pushes", 0)]

    def build(table):
        parent = BASE
        for part in table:
            parent = parent[part]
        keys = sorted(parent)
        return st.sampled_from(keys).flatmap(typo).map(lambda k: (table, k))

    def apply_for(table_and_key):
        table, key = table_and_key

        def apply(raw):
            parent = raw
            for part in table:
                parent = parent[part]
            parent[key] = 1.0
        return apply, (*table, key), "unknown key; "  # then "did you mean" or the valid keys

    return st.sampled_from(tables).flatmap(build).map(apply_for)


def geometry():
    """Cross-key mistakes: boxes overlapping, the goal inside a box, a name used twice."""
    def overlap(offset):
        def apply(raw):
            a, b = raw["obstacles"]
            b["position"] = [a["position"][0] + offset[0], a["position"][1] + offset[1]]
        return apply, ("obstacles", 1, "position"), "box overlaps obstacles[heavy]"

    def goal_inside(offset):
        def apply(raw):
            box = raw["obstacles"][0]
            raw["goal"] = [box["position"][0] + offset[0], box["position"][1] + offset[1]]
        return apply, ("goal",), "is inside this box"

    def duplicate(_):
        def apply(raw):
            raw["obstacles"][1]["name"] = raw["obstacles"][0]["name"]
        return apply, ("obstacles", 1, "name"), "duplicate obstacle name"

    inside = st.tuples(st.floats(-0.12, 0.12), st.floats(-0.12, 0.12))
    return st.one_of(inside.map(overlap), inside.map(goal_inside), st.just(0).map(duplicate))


MUTATIONS = st.one_of(
    st.sampled_from(NUMBERS).flatmap(lambda p: bad_number().map(lambda v: mutate(p, v))),
    st.sampled_from(POSITIVE).flatmap(
        lambda p: st.floats(-1e3, 0.0).map(lambda v: mutate(p, v))),
    st.sampled_from(STRINGS).flatmap(
        lambda p: st.one_of(st.integers(), st.just([])).map(lambda v: mutate(p, v))),
    st.sampled_from(FLAGS).flatmap(lambda p: retyped_flag().map(lambda v: mutate(p, v))),
    st.sampled_from(ARRAYS).flatmap(lambda p: st.sampled_from([[], [1.0], ["a", "b"]]).map(
        lambda v: mutate(p, v))),
    unknown_key(),
    geometry(),
)


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutation=MUTATIONS)
def test_malformed_scenario_file_is_one_clean_error(mutation, tmp_path, capsys):
    apply, path, expect = mutation
    raw = copy.deepcopy(BASE)
    apply(raw)
    file = tmp_path / "broken.toml"
    file.write_text(tomli_w.dumps(raw))
    code = main(["scenario", "show", str(file)])
    out, err = capsys.readouterr()
    assert code == 2, f"accepted: {path} in\n{file.read_text()}"
    assert out == "" and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"safewalk: error: {file}:")
    # The file and the line of the key (or of its table) come first, then the key itself.
    assert re.match(rf"safewalk: error: {re.escape(str(file))}:\d+: ", lines[0]), lines[0]
    top = path[0] if path[0] != "controller" else ".".join(str(p) for p in path[:2])
    assert top in lines[0], lines[0]
    assert expect in lines[0], lines[0]


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.one_of(
    st.text(max_size=30),
    st.tuples(st.sampled_from([".".join(map(str, p)) for p in NUMBERS[:40]] + ["goal", "x"]),
              st.sampled_from(["nan", "inf", "-1e400", "[", "{", "'a'", "[1,", "1e300", "",
                               "true", "[nan, 0]"])).map("=".join)))
def test_any_set_value_is_accepted_or_one_clean_error(text, capsys):
    code = main(["scenario", "show", "paper", "--set", text])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    if code == 0:
        assert out.startswith("# safewalk scenario")
    else:
        assert code == 2 and out == ""
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("safewalk: error: ")
