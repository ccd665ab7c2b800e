"""Safety filters: paper's hierarchical QP, strict lexicographic priorities, all-hard baseline."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, minimize

from safewalk.config import SafetyConfig
from safewalk.safety.cbf import DiskBarrier, barrier_constraint
from safewalk.safety.filters import (
    HardFilter,
    LexicographicFilter,
    PaperFilter,
)

TOL = 1e-5  # the filters' default reporting tolerance [m²/s²]
# The lexicographic slack stages carry a 1e-6 regulariser on ‖u − u^d‖²
# (filters/lexicographic.py), which can over-relax a level or move u by ~1e-5 beyond the exact
# lexicographic optimum.
SLACK_TOL = 5e-5
VIOLATION = 2e-6  # DAQP's primal tolerance 1e-6, with round-off headroom [m²/s²]
K1 = K2 = 3.0
U_MAX = 3.0
DT = 0.01
GOAL = np.array([4.0, 0.0])
# Two overlapping disks (centres 0.7 m apart, radius 0.5 m) across the straight path to GOAL.
HEAVY = DiskBarrier((2.0, 0.35), 0.5)
LIGHT = DiskBarrier((2.0, -0.35), 0.5)
# Sampling tolerance on h for a ZOH input at DT [m²].
H_TOL = 1e-3


# --- references ----------------------------------------------------------------------------


def box_rows(u_max):
    """|u_j| ≤ u_max,j as rows (c, d) meaning cᵀu ≥ d."""
    u_max = np.broadcast_to(u_max, (2,))
    return [(np.array(c), -m) for c, m in (((1, 0), u_max[0]), ((-1, 0), u_max[0]),
                                           ((0, 1), u_max[1]), ((0, -1), u_max[1]))]


def brute_qp(h, f, rows, u_max=None, tol=VIOLATION):
    """Exact min ½uᵀHu + fᵀu s.t. cᵀu ≥ d (and the box) by enumerating active sets in 2-D.

    A candidate counts as feasible within `tol`; None if none is.
    """
    cons = list(rows) + (box_rows(u_max) if u_max is not None else [])
    h_inv = np.linalg.inv(h)
    free = -h_inv @ f
    candidates = [free]
    for c, d in cons:
        den = c @ h_inv @ c
        if den > 1e-12:
            candidates.append(free + h_inv @ c * (d - c @ free) / den)
    for (c1, d1), (c2, d2) in itertools.combinations(cons, 2):
        m = np.array([c1, c2], dtype=float)
        if abs(np.linalg.det(m)) > 1e-9:
            candidates.append(np.linalg.solve(m, [d1, d2]))
    feasible = [u for u in candidates if all(c @ u >= d - tol for c, d in cons)]
    if not feasible:
        return None
    return min(feasible, key=lambda u: 0.5 * u @ h @ u + f @ u)


def lp_min_slack(hard, soft, u_max):
    """min s s.t. hard rows, soft rows + s ≥ b, s ≥ 0, box; None if the hard part is infeasible."""
    a_ub = [[-c[0], -c[1], 0.0] for c, _ in hard] + [[-c[0], -c[1], -1.0] for c, _ in soft]
    b_ub = [-d for _, d in hard] + [-d for _, d in soft]
    u_max = np.broadcast_to(u_max, (2,))
    res = linprog([0, 0, 1], A_ub=a_ub or None, b_ub=b_ub or None, method="highs",
                  bounds=[(-u_max[0], u_max[0]), (-u_max[1], u_max[1]), (0, None)])
    return res.fun if res.status == 0 else None


def feasible(rows, u_max):
    return lp_min_slack(rows, [], u_max) is not None


def brake(x, u_max, k_brake=2.0):
    return np.clip(-k_brake * np.asarray(x)[2:], -u_max, u_max)


# --- strategies ----------------------------------------------------------------------------

vec = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)).map(np.array)
row = st.tuples(vec, st.floats(-10.0, 10.0)).filter(lambda r: np.linalg.norm(r[0]) > 0.2)
u_des = st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)).map(np.array)
u_bound = st.floats(0.5, 5.0)
state = st.tuples(*[st.floats(-2.0, 2.0)] * 4).map(np.array)


def grid(low, high, step):
    """Multiples of a power-of-two step in [low, high]: exact in binary floating point."""
    return st.integers(round(low / step), round(high / step)).map(lambda k: k * step)


# Instances on a dyadic grid (a in 1/16, b in 1/64, u_max in 1/8 steps) for the reference
# comparisons: degenerate geometry (parallel or opposing rows, a feasible set collapsing to a
# segment) is then exact instead of at the solvers' tolerance scale, where a row 1e-7 out of
# reach is "feasible" to DAQP and "infeasible" to the reference, both rightly.
grid_row = st.tuples(st.tuples(grid(-2, 2, 1 / 16), grid(-2, 2, 1 / 16)).map(np.array),
                     grid(-10, 10, 1 / 64)).filter(lambda r: np.linalg.norm(r[0]) > 0.2)
grid_bound = grid(0.5, 5.0, 1 / 8)


def as_levels(rows_per_level):
    return [[(np.asarray(a, float) * 1.0, float(b)) for a, b in lvl] for lvl in rows_per_level]


# --- scenario ------------------------------------------------------------------------------


def two_disk_levels(x):
    a1, b1, h1 = barrier_constraint(x, HEAVY, K1, K2)
    a2, b2, h2 = barrier_constraint(x, LIGHT, K1, K2)
    return [[(a1, b1)], [(a2, b2)]], h1, h2


def desired(x):
    return np.clip(2.0 * (GOAL - x[:2]) - 2.5 * x[2:], -U_MAX, U_MAX)


def simulate(filt, x0, seconds=12.0, check=None):
    """Discrete-time double integrator (exact ZOH at DT) under the filtered PD-to-goal input."""
    x = np.array(x0, dtype=float)
    h = []
    results = []
    for _ in range(round(seconds / DT)):
        levels, h1, h2 = two_disk_levels(x)
        u_d = desired(x)
        res = filt(x, u_d, levels)
        if check is not None:
            check(x, u_d, levels, res)
        h.append((h1, h2))
        results.append(res)
        x = np.concatenate((x[:2] + DT * x[2:] + 0.5 * DT**2 * res.u, x[2:] + DT * res.u))
    return x, np.array(h), results


# --- lexicographic filter ------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(levels=st.lists(st.lists(grid_row, min_size=1, max_size=2), min_size=1, max_size=3),
       u_d=u_des, u_max=grid_bound, x=state)
def test_lexicographic_matches_sequential_lp_reference(levels, u_d, u_max, x):
    """Each level's violation is the least the higher levels (as achieved) allow, the primary
    is never violated, and u is the closest input to u^d given those violations.

    Strict priorities are discontinuous (a 1e-7 gain at level k may be worth any loss below),
    so levels below the first relaxed one are checked against the violations the filter actually
    achieved above them, the self-consistent reading of "within tolerance".
    """
    res = LexicographicFilter(u_max)(x, u_d, levels)
    if not feasible(levels[0], u_max):
        assert res.status == "fallback"
        np.testing.assert_allclose(res.u, brake(x, u_max))
        return
    assert res.status != "fallback"
    assert res.slack[0] <= VIOLATION
    for k in range(1, len(levels)):
        # The least violation given the higher levels as achieved, bracketed by reading them
        # with and without DAQP's feasibility tolerance: near-parallel opposing rows make the
        # exact value jump within that tolerance (a 1e-6 wide strip can reach the bound).
        tight = [(a, b - res.slack[j]) for j in range(k) for a, b in levels[j]]
        loose = [(a, b - res.slack[j] - VIOLATION) for j in range(k) for a, b in levels[j]]
        least = lp_min_slack(tight, levels[k], u_max)
        assert lp_min_slack(loose, levels[k], u_max) - SLACK_TOL <= res.slack[k]
        if least is not None:
            assert res.slack[k] <= least + SLACK_TOL
        if k == 1:  # the primary as given
            assert res.slack[1] <= lp_min_slack(levels[0], levels[1], u_max) + SLACK_TOL
        if res.slack[k] > TOL:  # relaxed only if it conflicts with the levels above
            assert not feasible(loose + list(levels[k]), u_max)
    # u is feasible for the rows relaxed by its own violations, so the closest feasible point of
    # that set, found with round-off tolerance only (a looser test would let the reference gain
    # from violations the filter may not use), can be no farther from u^d than u should be.
    relaxed = [(a, b - s) for lvl, s in zip(levels, res.slack, strict=True) for a, b in lvl]
    u_ref = brute_qp(np.eye(2), -u_d, relaxed, u_max, tol=1e-10)
    assert u_ref is not None
    assert np.sum((res.u - u_d) ** 2) <= np.sum((u_ref - u_d) ** 2) + SLACK_TOL


def test_lexicographic_strict_order_of_three_levels():
    # Box |u| ≤ 1; L2 wants u_y ≥ 2, L3 wants u_y ≤ −2: whichever ranks higher wins fully.
    up, down = [((0.0, 1.0), 2.0)], [((0.0, -1.0), 2.0)]
    primary = [((-1.0, 0.0), -0.5)]  # u_x ≤ 0.5
    filt = LexicographicFilter(1.0)
    res = filt(np.zeros(4), (1.0, 0.0), [primary, up, down])
    np.testing.assert_allclose(res.u, (0.5, 1.0), atol=1e-7)
    np.testing.assert_allclose(res.slack, (0.0, 1.0, 3.0), atol=1e-6)
    assert res.status == "relaxed" and res.active == (True, True, True)
    assert res.exit_flags[0] < 1 and len(res.exit_flags) == 1  # single rows: polygon stages
    swapped = filt(np.zeros(4), (1.0, 0.0), [primary, down, up])
    np.testing.assert_allclose(swapped.u, (0.5, -1.0), atol=1e-7)
    np.testing.assert_allclose(swapped.slack, (0.0, 1.0, 3.0), atol=1e-6)


def test_lexicographic_skips_empty_levels():
    # No primary; the only level conflicts with the box and is relaxed, not a fallback.
    res = LexicographicFilter(1.0)(np.zeros(4), (0.0, 0.0), [[], [((1.0, 0.0), 3.0)], []])
    np.testing.assert_allclose(res.u, (1.0, 0.0), atol=1e-7)
    np.testing.assert_allclose(res.slack, (0.0, 2.0, 0.0), atol=1e-6)
    assert res.status == "relaxed"


# --- paper filter --------------------------------------------------------------------------


def printed_paper_qp(u_d, primary, secondary, weight, u_max):
    """The printed problem solved directly by SLSQP: u^i, then (u, δ) with δ explicit."""
    (a1, b1), (a2, b2) = primary, secondary
    opts = {"ftol": 1e-15, "maxiter": 200}
    secondary_con = [{"type": "ineq", "fun": lambda u: a2 @ u - b2}]
    inter = minimize(lambda u: np.sum((u_d - u) ** 2), np.zeros(2), method="SLSQP",
                     bounds=[(-u_max, u_max)] * 2, options=opts, constraints=secondary_con)
    if a2 @ inter.x < b2 - 1e-9:  # secondary infeasible with the bounds: drop them
        inter = minimize(lambda u: np.sum((u_d - u) ** 2), np.zeros(2), method="SLSQP",
                         options=opts, constraints=secondary_con)
    u_i = inter.x
    res = minimize(lambda z: np.sum((u_d - z[:2]) ** 2) + weight * z[2] ** 2, np.zeros(3),
                   method="SLSQP", bounds=[(-u_max, u_max)] * 2 + [(None, None)], options=opts,
                   constraints=[{"type": "ineq", "fun": lambda z: a1 @ z[:2] - b1},
                                {"type": "eq", "fun": lambda z: z[2] - a2 @ (z[:2] - u_i)}])
    # Status 8 ("positive directional derivative in line search") is SLSQP stopping at the
    # optimum without its last line-search succeeding; the comparison below still checks it.
    assert res.status in (0, 8)
    return res.x[:2]


def eliminated_paper_qp(u_d, primary, secondary, weight, u_max):
    """Exact solution of the same QP with δ eliminated: H = I + W a₂a₂ᵀ, f = −(u^d + W a₂a₂ᵀu^i)."""
    a2, _ = secondary
    u_i = brute_qp(np.eye(2), -u_d, [secondary], u_max)
    if u_i is None:
        u_i = brute_qp(np.eye(2), -u_d, [secondary])
    g = weight * np.outer(a2, a2)
    return brute_qp(np.eye(2) + g, -(u_d + g @ u_i), [primary], u_max)


@settings(max_examples=100, deadline=None)
@given(primary=row, secondary=row, u_d=u_des, weight=st.floats(0.0, 5.0),
       u_max=u_bound, x=state)
def test_paper_filter_matches_exact_qp(primary, secondary, u_d, weight, u_max, x):
    res = PaperFilter(u_max, weight)(x, u_d, [[primary], [secondary]])
    if not feasible([primary], u_max):
        assert res.status == "fallback"
        np.testing.assert_allclose(res.u, brake(x, u_max))
        return
    assert primary[0] @ res.u >= primary[1] - VIOLATION
    # Both sides are solved to ~1e-6 (DAQP's tolerance, the reference's own bound handling):
    # compare at 5e-6, e.g. u_max = 0.99999 gave 0.999990 against a reference 0.999992.
    np.testing.assert_allclose(
        res.u, eliminated_paper_qp(u_d, primary, secondary, weight, u_max), atol=5e-6)


@pytest.mark.parametrize(
    ("primary", "secondary", "u_d", "weight", "u_max"),
    [
        # Primary active, secondary inactive: the W term bends u (docs/design.md §4.4).
        (((-1.6, -0.6), 1.0), ((1.2, -2.0), -4.0), (2.0, 0.5), 1.0, 3.0),
        # Both active, the secondary traded off (relaxed).
        (((-2.0, -0.6), 0.5), ((-2.0, 0.6), 1.5), (3.0, 0.0), 0.5, 3.0),
        # Secondary infeasible with the box: u^i from the unbounded problem.
        (((0.0, -1.0), -0.5), ((1.0, 0.0), 4.0), (0.0, 1.0), 2.0, 1.0),
        # Box active in the final QP (u_y = −1).
        (((1.0, 0.0), 0.5), ((0.0, 1.0), -0.5), (-2.0, -3.0), 1.0, 1.0),
    ],
)
def test_paper_filter_matches_printed_problem_solved_by_slsqp(
    primary, secondary, u_d, weight, u_max
):
    primary = (np.array(primary[0]), primary[1])
    secondary = (np.array(secondary[0]), secondary[1])
    u_d = np.array(u_d)
    res = PaperFilter(u_max, weight)(np.zeros(4), u_d, [[primary], [secondary]])
    direct = printed_paper_qp(u_d, primary, secondary, weight, u_max)
    np.testing.assert_allclose(res.u, direct, atol=1e-6)
    assert res.status != "fallback"


@settings(max_examples=60, deadline=None)
@given(primary=st.lists(row, max_size=2), secondary=st.lists(row, min_size=2, max_size=3),
       u_d=u_des, weight=st.floats(0.01, 5.0), u_max=u_bound)
def test_paper_filter_with_several_secondary_rows_matches_exact_qp(
    primary, secondary, u_d, weight, u_max
):
    assume(feasible(primary, u_max))
    u_i = brute_qp(np.eye(2), -u_d, secondary, u_max)
    assume(u_i is not None)  # the infeasible-u^i rules are tested deterministically below
    g = weight * sum(np.outer(a, a) for a, _ in secondary)
    expected = brute_qp(np.eye(2) + g, -(u_d + g @ u_i), primary, u_max)
    res = PaperFilter(u_max, weight)(np.zeros(4), u_d, [primary, secondary])
    # 1e-5: a degenerate u^i (rows pinning u_y = 0 from both sides) is solved only to the QP
    # solver's tolerance (found: 2e-6 off at |u| ~ 1e-5).
    np.testing.assert_allclose(res.u, expected, atol=1e-5)
    assert all(f == 1 for f in res.exit_flags)  # no retry of u^i was needed


@pytest.mark.parametrize(
    ("secondary", "u_i", "flags"),
    [
        # Infeasible with the box |u| ≤ 1 only: u^i from the unbounded problem.
        ([((1.0, 0.0), 2.0), ((0.0, 1.0), 2.0)], (2.0, 2.0), (-1, 1, 1)),
        # Conflicting rows: no u^i at all, u^i = u^d.
        ([((1.0, 0.0), 1.0), ((-1.0, 0.0), 1.0)], (0.5, -0.5), (-1, -1, 1)),
    ],
)
def test_paper_filter_intermediate_input_when_secondary_infeasible(secondary, u_i, flags):
    u_d = np.array([0.5, -0.5])
    primary = [((1.0, 1.0), -0.5)]
    res = PaperFilter(1.0, weight=2.0)(np.zeros(4), u_d, [primary, secondary])
    g = 2.0 * sum(np.outer(a, a) for a, _ in secondary)
    expected = brute_qp(np.eye(2) + g, -(u_d + g @ np.array(u_i)),
                        [(np.array(a), b) for a, b in primary], 1.0)
    np.testing.assert_allclose(res.u, expected, atol=1e-7)
    assert res.exit_flags == flags and res.status == "relaxed"


def test_paper_filter_rejects_more_than_two_levels():
    with pytest.raises(ValueError, match="at most 2"):
        PaperFilter(1.0, 1.0)(np.zeros(4), (0.0, 0.0), [[], [], []])


def test_paper_filter_takes_its_weight_from_the_config():
    filt = PaperFilter.from_config(SafetyConfig(weight=0.25, accel_max=0.8, k_brake=3.0))
    assert (filt.weight, filt.k_brake) == (0.25, 3.0)
    np.testing.assert_array_equal(filt.u_max, (0.8, 0.8))


def test_toy_far_inactive_secondary_paper_freezes_motion_along_its_gradient():
    # Primary active (moving at the heavy disk), secondary disk far behind-left and inactive.
    x = np.array([0.0, 0.0, 1.0, 0.0])
    heavy = DiskBarrier((1.2, 0.3), 0.5)
    light = DiskBarrier((-3.0, -3.0), 0.3)
    a1, b1, _ = barrier_constraint(x, heavy, K1, K2)
    a2, b2, h2 = barrier_constraint(x, light, K1, K2)
    levels = [[(a1, b1)], [(a2, b2)]]
    u_d = np.array([2.0, 0.0])
    assert h2 > 10.0 and a2 @ u_d > b2 + 10.0  # far and inactive
    paper = PaperFilter(U_MAX, weight=1.0)(x, u_d, levels)
    lex = LexicographicFilter(U_MAX)(x, u_d, levels)
    projection = brute_qp(np.eye(2), -u_d, [(a1, b1)], U_MAX)
    # Lexicographic: the secondary plays no role, u is the projection onto the primary.
    np.testing.assert_allclose(lex.u, projection, atol=1e-7)
    assert lex.active == (True, False) and lex.slack == (0.0, 0.0)
    # Paper: the W(a₂ᵀ(u − u^i))² term keeps a₂ᵀu near a₂ᵀu^d = a₂ᵀu^i, bending u away.
    assert np.linalg.norm(paper.u - lex.u) > 0.3
    assert abs(a2 @ (paper.u - u_d)) < 0.1 * abs(a2 @ (lex.u - u_d))
    assert paper.status == "ok" and paper.active == (True, False)
    assert np.sum((paper.u - u_d) ** 2) > np.sum((lex.u - u_d) ** 2) + 0.1


# --- trajectories on the infeasible path ---------------------------------------------------


def test_deadlock_path_paper_passes_lexicographic_and_hard_stall():
    """Goal behind the overlapping pair: the printed filter trades h2 for progress; strict
    priorities (goal last) and all-hard stop in front, since braking satisfies both disks."""
    x0 = (0.0, 0.02, 0.0, 0.0)

    def no_primary_violation(x, u_d, levels, res):
        assert res.status != "fallback"
        (a1, b1), = levels[0]
        assert a1 @ res.u >= b1 - VIOLATION

    x_paper, h_paper, _ = simulate(PaperFilter(U_MAX, weight=1.0), x0, check=no_primary_violation)
    assert np.linalg.norm(x_paper[:2] - GOAL) < 0.02
    assert h_paper[:, 0].min() >= -H_TOL
    assert h_paper[:, 1].min() < -0.1  # went through the light disk

    hard = HardFilter(U_MAX)

    def same_as_hard(x, u_d, levels, res):
        # Nothing conflicts pointwise, so strict priorities reduce to the all-hard QP.
        ref = hard(x, u_d, levels)
        assert res.status == ref.status == "ok"
        np.testing.assert_allclose(res.u, ref.u, atol=1e-9)

    x_lex, h_lex, _ = simulate(LexicographicFilter(U_MAX), x0, check=same_as_hard)
    assert h_lex.min() >= -H_TOL
    assert x_lex[0] < HEAVY.center[0] - 0.3 and np.linalg.norm(x_lex[2:]) < 1e-2


def test_pinned_against_heavy_lexicographic_keeps_primary_and_hard_falls_back():
    """Start inside the light disk next to the heavy one: the two conditions conflict."""
    x0 = (2.0, -0.2, 0.0, 0.0)  # h_heavy = 0.0525 ≥ 0, h_light = −0.2275 < 0
    relaxed_steps = []

    def relax_only_on_conflict(x, u_d, levels, res):
        (a1, b1), = levels[0]
        assert res.status != "fallback" and a1 @ res.u >= b1 - VIOLATION
        if res.slack[1] > TOL:
            relaxed_steps.append(res.slack[1])
            assert not feasible(levels[0] + levels[1], U_MAX)
        else:
            assert res.status == "ok"

    x_lex, h_lex, _ = simulate(LexicographicFilter(U_MAX), x0, check=relax_only_on_conflict)
    assert relaxed_steps  # the conflict really happened
    assert h_lex[:, 0].min() >= -H_TOL
    assert np.linalg.norm(x_lex[:2] - GOAL) < 0.02

    x_hard, _, hard_results = simulate(HardFilter(U_MAX), x0, seconds=1.0)
    assert hard_results[0].status == "fallback" and hard_results[0].exit_flags[0] < 0
    assert all(r.status == "fallback" for r in hard_results)
    np.testing.assert_allclose(x_hard, x0)  # brakes from rest: stays, never reaches the goal


# --- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: PaperFilter(1.0, weight=-0.1), "weight W"),
        (lambda: PaperFilter(1.0, weight=float("nan")), "weight W"),
        (lambda: LexicographicFilter(0.0), "u_max"),
        (lambda: HardFilter((1.0, -1.0)), "u_max"),
        (lambda: HardFilter(1.0, k_brake=0.0), "k_brake"),
        (lambda: LexicographicFilter(1.0, tol=0.0), "tol"),
    ],
)
def test_rejects_bad_parameters(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_workspace_grows_for_many_conditions():
    rows = [((np.cos(t), np.sin(t)), -1.0) for t in np.linspace(0, 6, 20)]
    res = HardFilter(5.0)(np.zeros(4), (4.0, 0.0), [rows[:10], rows[10:]])
    expected = brute_qp(np.eye(2), -np.array([4.0, 0.0]),
                        [(np.array(a), b) for a, b in rows], 5.0)
    np.testing.assert_allclose(res.u, expected, atol=1e-7)
