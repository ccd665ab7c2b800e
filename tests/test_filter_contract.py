"""The contract of every registered safety filter (pink's ``test_barrier`` pattern).

Every test is parameterised over ``safewalk.safety.filters.FILTERS``, so a filter registered
later is checked without editing this file. Each filter is built as the planner builds it
(``from_config``) and fed as the planner feeds it (``levels``, then ``with_progress``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.config import SafetyConfig
from safewalk.safety.cbf import DiskBarrier, barrier_constraint
from safewalk.safety.filters import FILTERS, FilterResult, SafetyFilter

U_MAX = 0.5  # the planner's default acceleration bound [m/s²]
K_BRAKE = 1.5  # not the default, so that a filter ignoring the configured gain fails [1/s]
VIOLATION = 2e-6  # DAQP's primal tolerance 1e-6, with round-off headroom [m²/s²]
NAMES = list(FILTERS)


def make(name: str) -> SafetyFilter:
    return FILTERS[name].from_config(SafetyConfig(filter=name, accel_max=U_MAX, k_brake=K_BRAKE))


def planner_levels(filt, rows, order, u_d):
    """The condition levels as the planner hands them to the filter."""
    return filt.with_progress([[rows[i] for i in level] for level in filt.levels(order)], u_d)


def brake(x):
    return np.clip(-K_BRAKE * np.asarray(x)[2:], -U_MAX, U_MAX)


def grid(low, high, step):
    """Multiples of a power-of-two step in [low, high]: exact in binary floating point."""
    return st.integers(round(low / step), round(high / step)).map(lambda k: k * step)


# Condition rows (a, b) for aᵀu ≥ b on a dyadic grid, so that degenerate geometry is exact.
direction = st.tuples(grid(-2, 2, 1 / 16), grid(-2, 2, 1 / 16)).map(np.array).filter(
    lambda a: np.linalg.norm(a) > 0.2)
row = st.tuples(direction, grid(-2, 2, 1 / 64))
state = st.tuples(*[st.floats(-2.0, 2.0)] * 4).map(np.array)
inside = st.tuples(*[st.floats(-U_MAX, U_MAX)] * 2).map(np.array)
anywhere = st.tuples(*[st.floats(-3 * U_MAX, 3 * U_MAX)] * 2).map(np.array)
margin = st.floats(1e-3, 1.0)  # above the reporting tolerance 1e-5


@st.composite
def obstacles(draw, rows=row, min_size=0):
    """One condition row per obstacle and a priority order of the obstacles."""
    n = draw(st.integers(min_size, 5))
    return draw(st.lists(rows, min_size=n, max_size=n)), draw(st.permutations(range(n)))


# --- registry and grouping -----------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_registered_under_its_name_and_built_from_the_config(name):
    filt = make(name)
    assert FILTERS[name].name == name
    assert type(filt) is FILTERS[name]
    np.testing.assert_array_equal(filt.u_max, (U_MAX, U_MAX))
    assert filt.k_brake == K_BRAKE


@pytest.mark.parametrize("name", NAMES)
@given(order=st.integers(0, 6).flatmap(lambda n: st.permutations(range(n))))
def test_levels_hold_every_obstacle_once_in_priority_order(name, order):
    levels = make(name).levels(tuple(order))
    assert [i for level in levels for i in level] == list(order)
    assert all(levels)


@pytest.mark.parametrize("name", NAMES)
@given(problem=obstacles(), u_d=anywhere)
def test_progress_keeps_the_obstacle_levels_in_order_primary_first(name, problem, u_d):
    rows, order = problem
    filt = make(name)
    levels = [[rows[i] for i in level] for level in filt.levels(order)]
    out = filt.with_progress(levels, u_d)
    remaining = iter(out)
    assert all(any(level is other for other in remaining) for level in levels)
    if levels:
        assert out[0] is levels[0]


# --- the filter ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=150, deadline=None)
@given(problem=obstacles(), u_d=anywhere, x=state)
def test_input_bounds_hold_and_the_result_describes_every_level(name, problem, u_d, x):
    rows, order = problem
    filt = make(name)
    levels = planner_levels(filt, rows, order, u_d)
    res = filt(x, u_d, levels)
    assert isinstance(res, FilterResult)
    assert np.all(np.abs(res.u) <= U_MAX)  # the box is hard: clamped, not within a tolerance
    assert res.status in ("ok", "relaxed", "fallback")
    assert len(res.slack) == len(res.active) == len(levels)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=150, deadline=None)
@given(problem=obstacles(min_size=1), u_d=anywhere, x=state)
def test_primary_holds_unless_the_filter_brakes(name, problem, u_d, x):
    rows, order = problem
    filt = make(name)
    levels = planner_levels(filt, rows, order, u_d)
    res = filt(x, u_d, levels)
    if res.status == "fallback":
        np.testing.assert_array_equal(res.u, brake(x))
    else:
        assert all(np.dot(a, res.u) >= b - VIOLATION for a, b in levels[0])


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=100, deadline=None)
@given(problem=obstacles(rows=st.tuples(direction, margin)), u_d=inside, x=state)
def test_safe_u_d_is_returned_exactly_without_a_qp(name, problem, u_d, x):
    # b = aᵀu^d − margin: every obstacle's condition holds at u^d (and the tracking level of
    # a filter that adds one holds there with equality).
    rows, order = problem
    rows = [(a, float(a @ u_d) - m) for a, m in rows]
    filt = make(name)
    res = filt(x, u_d, planner_levels(filt, rows, order, u_d))
    np.testing.assert_array_equal(res.u, u_d)
    assert res.status == "ok" and res.exit_flags == ()
    assert not any(res.slack)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=100, deadline=None)
@given(problem=obstacles(rows=st.tuples(direction, margin)), u_d=anywhere, x=state)
def test_u_d_clipped_to_the_bounds_is_returned_exactly_when_it_is_safe(name, problem, u_d, x):
    # The obstacles' levels only: a tracking level asks for u^d itself, outside the bounds.
    rows, order = problem
    clipped = np.clip(u_d, -U_MAX, U_MAX)
    rows = [(a, float(a @ clipped) - m) for a, m in rows]
    filt = make(name)
    res = filt(x, u_d, [[rows[i] for i in level] for level in filt.levels(order)])
    np.testing.assert_array_equal(res.u, clipped)
    assert res.status == "ok" and res.exit_flags == ()
    assert not any(res.active)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=100, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), excess=st.floats(1e-3, 5.0), others=obstacles(),
       u_d=anywhere, x=state)
def test_infeasible_primary_brakes(name, angle, excess, others, u_d, x):
    # max over the box of aᵀu is Σ|a_j| u_max < b: no admissible input keeps the primary.
    a = np.array([math.cos(angle), math.sin(angle)])
    primary = (a, float(np.sum(np.abs(a))) * U_MAX + excess)
    rows, order = others
    rows = [primary, *rows]
    filt = make(name)
    res = filt(x, u_d, planner_levels(filt, rows, [0, *(i + 1 for i in order)], u_d))
    assert res.status == "fallback"
    np.testing.assert_array_equal(res.u, brake(x))
    assert res.slack[0] > 0.0


@pytest.mark.parametrize("name", NAMES)
def test_heading_into_an_obstacle_too_fast_to_stop_brakes(name):
    # 3 m/s straight at a disk 0.2 m from its edge, |u| ≤ 0.5 m/s²: the CBF cannot be kept.
    x = np.array([1.2, 0.35, 3.0, 0.2])
    disks = [DiskBarrier((2.0, 0.35), 0.5), DiskBarrier((2.0, -0.35), 0.5)]
    rows = [barrier_constraint(x, disk, 3.0, 3.0)[:2] for disk in disks]
    filt = make(name)
    res = filt(x, np.array([1.0, 0.0]), planner_levels(filt, rows, (0, 1), np.array([1.0, 0.0])))
    assert res.status == "fallback"
    np.testing.assert_allclose(res.u, (-0.5, -0.3))  # clip(−1.5 φ̇, ±0.5)
    assert res.slack[0] > 0.0


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=60, deadline=None)
@given(first=obstacles(), second=obstacles(), u_d=st.lists(anywhere, min_size=2, max_size=2),
       x=state)
def test_the_result_depends_on_the_call_alone(name, first, second, u_d, x):
    # The preallocated buffers carry nothing from one call to the next.
    used = make(name)
    used(x, u_d[0], planner_levels(used, *first, u_d[0]))
    fresh = make(name)
    again = used(x, u_d[1], planner_levels(used, *second, u_d[1]))
    expected = fresh(x, u_d[1], planner_levels(fresh, *second, u_d[1]))
    np.testing.assert_array_equal(again.u, expected.u)
    assert again[1:] == expected[1:]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    ("x", "u_d", "levels", "match"),
    [
        (np.zeros(3), (0.0, 0.0), [], "x must have 4"),
        (np.zeros(4), (0.0, 0.0, 0.0), [], "x must have 4"),
        (np.zeros(4), (np.nan, 0.0), [], "finite"),
        (np.zeros(4), (0.0, 0.0), [[((1.0, 0.0, 0.0), 1.0)]], "2 entries"),
        (np.zeros(4), (0.0, 0.0), [[((1.0, 0.0), float("nan"))]], "finite"),
    ],
)
def test_malformed_inputs_are_rejected(name, x, u_d, levels, match):
    with pytest.raises(ValueError, match=match):
        make(name)(x, u_d, levels)
