"""Offline analysis of the observers (``safewalk.analysis.dob_stability``): disturbance
rejection on the linear step-to-step loop, stability under model mismatch, the report."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from dob_reference import q_filter_transfer_function
from safewalk.analysis import dob_stability
from safewalk.analysis.dob_stability import (
    closed_loop_spectral_radius,
    compare_observers,
    mismatch_margin,
    plot_stability_region,
    shipped_gait,
    simulate_s2s,
    sweep_mismatch,
)
from safewalk.config import DobConfig
from safewalk.gait.dob import QFilter, StateDob, VelocityDob, make_observer
from safewalk.gait.hlip import HlipModel, deadbeat_gain, p1_orbit, spectral_radius
from safewalk.geometry import GRAVITY

MODEL, K = shipped_gait()
NYQUIST = 0.5 / MODEL.step_period
A, B = MODEL.A, MODEL.B
M = np.linalg.inv(np.eye(2) - A)
DESIGNS = {"paper": DobConfig(kind="paper"), "state": DobConfig(kind="state"),
           "speed": DobConfig(kind="state", hold="speed")}

cutoffs = st.floats(0.02, 0.99 * NYQUIST)
orders = st.integers(1, 4)


def observers(**params):
    """Each design with the shipped DobConfig() parameters, or these overrides."""
    return {name: make_observer(dataclasses.replace(config, **params), MODEL, K)
            for name, config in DESIGNS.items()}


def q_lfilter(q: QFilter, signal):
    """Independent oracle: scipy's lfilter with Q(z) = (1 − a)ⁿ z⁻¹ / (1 − a z⁻¹)ⁿ."""
    num, den = q_filter_transfer_function(q)
    # Dividing num and den by zⁿ turns descending powers of z into ascending powers of z⁻¹.
    return scipy.signal.lfilter(np.r_[0.0, num], den, signal)


def no_dob_error(d=0.0, w=(0.0, 0.0)):
    """Steady state e = (A + BK) e + B d + w of the plain law."""
    return np.linalg.solve(np.eye(2) - A - np.outer(B, K), B * d + np.asarray(w))


# --- disturbance rejection on the linear H-LIP --------------------------------------------------


@settings(max_examples=40)
@given(cutoffs, orders, st.lists(st.floats(-0.1, 0.1), min_size=5, max_size=40))
def test_velocity_dob_correction_is_minus_q_of_the_disturbance(cutoff, order, d):
    """Nominal plant: the paper DOB cancels exactly Q d, the effective input is (1 − Q) d."""
    d = np.r_[0.0, d]  # the first step is never observed (warm-up)
    obs = VelocityDob(MODEL, cutoff, order)
    run = simulate_s2s(MODEL, K, 0.3, len(d), obs, d=d, x0=[0.02, 0.4])
    np.testing.assert_allclose(run.corrections, -q_lfilter(obs.q_filter, d), atol=1e-12)


@settings(max_examples=40)
@given(cutoffs, orders, st.lists(st.floats(-0.1, 0.1), min_size=5, max_size=40))
def test_state_dob_cancels_the_matched_part_like_the_paper(cutoff, order, d):
    d = np.r_[0.0, d]
    obs = StateDob(MODEL, K, cutoff, order)
    run = simulate_s2s(MODEL, K, 0.3, len(d), obs, d=d)
    np.testing.assert_allclose(run.corrections, -q_lfilter(obs.q_filter, d), atol=1e-12)


@pytest.mark.parametrize(
    "d",
    [np.full(150, 0.03), np.r_[np.zeros(20), np.full(130, -0.04)]],
    ids=["constant", "step"],
)
def test_matched_disturbance_error_vanishes_with_dob_not_without(d):
    plain = simulate_s2s(MODEL, K, 0.3, len(d), None, d=d)
    np.testing.assert_allclose(plain.errors[-1], no_dob_error(d[-1]), atol=1e-12)
    assert np.linalg.norm(plain.errors[-1]) > 0.05
    for name in ("paper", "state"):
        run = simulate_s2s(MODEL, K, 0.3, len(d), observers()[name], d=d)
        np.testing.assert_allclose(run.errors[-1], 0.0, atol=1e-9, err_msg=name)
        assert run.corrections[-1] == pytest.approx(-d[-1], abs=1e-9)
        # The foot lands at u + d = u^H: no speed bias for a landing error.
        assert run.realized_steps[-1] == pytest.approx(run.target_step, abs=1e-9)


def test_speed_hold_keeps_the_commanded_step_and_shifts_the_orbit():
    d = 0.03
    run = simulate_s2s(MODEL, K, 0.3, 150, observers()["speed"], d=d)
    np.testing.assert_allclose(run.errors[-1], M @ B * d, atol=1e-9)
    assert run.steps[-1] == pytest.approx(run.target_step, abs=1e-9)


def test_paper_dob_unmatched_floor_matches_theory():
    """Steady state: e = (A+BK) e − B d̂ + w, and d̂ = P_n⁻¹y − u ⇒ (2 − τ) e_v / b₂ = K e."""
    w = np.array([0.01, 0.03])
    run = simulate_s2s(MODEL, K, 0.3, 200, observers()["paper"], w=w)
    lhs = np.zeros((3, 3))
    lhs[:2, :2] = np.eye(2) - A - np.outer(B, K)
    lhs[:2, 2] = B
    lhs[2, :2] = np.array([0.0, (2.0 - np.trace(A)) / B[1]]) - K
    floor = np.linalg.solve(lhs, np.r_[w, 0.0])[:2]
    np.testing.assert_allclose(run.errors[-1], floor, atol=1e-9)
    assert np.linalg.norm(floor) > 1e-3  # a scalar step cannot cancel a 2-D disturbance


def test_state_dob_unmatched_floor_is_position_only():
    w = np.array([0.01, 0.03])
    run = simulate_s2s(MODEL, K, 0.3, 200, observers()["state"], w=w)
    matched = (M[1] @ w) / (M[1] @ B)  # C M w⊥ = 0 for w⊥ = w − B d̂
    np.testing.assert_allclose(run.errors[-1], M @ (w - B * matched), atol=1e-9)
    assert run.errors[-1][1] == pytest.approx(0.0, abs=1e-9)
    assert abs(run.errors[-1][0]) > 1e-4
    assert run.steps[-1] == pytest.approx(run.target_step - matched, abs=1e-9)
    speed = simulate_s2s(MODEL, K, 0.3, 200, observers()["speed"], w=w)
    np.testing.assert_allclose(speed.errors[-1], M @ w, atol=1e-9)
    assert speed.steps[-1] == pytest.approx(speed.target_step, abs=1e-9)


@settings(max_examples=30)
@given(
    st.sampled_from(["paper", "state", "speed"]),
    st.floats(-0.1, 0.1),
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.8),
)
def test_zero_disturbance_dob_changes_nothing(name, p0, v0, velocity):
    """The inverse and the residual are exact for any state: no disturbance, no correction."""
    plain = simulate_s2s(MODEL, K, velocity, 30, None, x0=[p0, v0])
    run = simulate_s2s(MODEL, K, velocity, 30, observers()[name], x0=[p0, v0])
    assert np.max(np.abs(run.corrections)) <= 1e-12
    np.testing.assert_allclose(run.states, plain.states, atol=1e-12)


def test_state_dob_removes_the_velocity_error_of_model_mismatch():
    plant = HlipModel(z0=0.9 * MODEL.z0, t_ssp=1.1 * MODEL.t_ssp)
    plain = simulate_s2s(MODEL, K, 0.3, 150, None, plant=plant)
    run = simulate_s2s(MODEL, K, 0.3, 150, observers()["state"], plant=plant)
    assert abs(plain.errors[-1][1]) > 1e-3
    assert run.errors[-1][1] == pytest.approx(0.0, abs=1e-9)
    speed = simulate_s2s(MODEL, K, 0.3, 150, observers()["speed"], plant=plant)
    assert speed.steps[-1] == pytest.approx(speed.target_step, abs=1e-9)


def test_compare_observers_scores():
    out = compare_observers(MODEL, K, {"none": None, **observers()}, steps=120, d=0.03)
    assert abs(out["none"].final_error[1]) > 0.1
    assert abs(out["paper"].final_error[1]) < 1e-9
    assert abs(out["state"].final_error[1]) < 1e-9
    assert out["paper"].max_correction == pytest.approx(0.03, abs=1e-9)
    kick = compare_observers(MODEL, K, observers(), steps=120, w=(0.0, 0.05))
    assert kick["speed"].speed_error == pytest.approx(0.0, abs=1e-9)
    assert abs(kick["state"].final_error[1]) < 1e-9


def test_state_dob_matched_estimate():
    obs = StateDob(MODEL, K, 1.0, 1)
    run = simulate_s2s(MODEL, K, 0.3, 60, obs, d=0.02)
    assert obs.matched_estimate == pytest.approx(0.02, abs=1e-9)
    np.testing.assert_allclose(obs.estimate, B * 0.02, atol=1e-9)
    assert run.corrections[-1] == pytest.approx(-0.02, abs=1e-9)


# --- stability analysis -------------------------------------------------------------------------


def test_no_mismatch_no_dob_is_spectral_radius_of_a_plus_bk():
    rho = closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, K)
    assert rho == pytest.approx(spectral_radius(A + np.outer(B, K)), rel=1e-12)


def test_mismatch_without_dob_against_matrix_exponential():
    z0, t_ssp = 0.7, 0.42
    lam = math.sqrt(GRAVITY / z0)
    e = scipy.linalg.expm(np.array([[0.0, 1.0], [lam**2, 0.0]]) * t_ssp)
    expected = spectral_radius(e + np.outer(-e[:, 0], K))
    assert closed_loop_spectral_radius(MODEL, z0, t_ssp, K) == pytest.approx(expected, rel=1e-9)


@given(cutoffs, orders, st.sampled_from(["paper", "state", "speed"]))
def test_no_mismatch_separation(cutoff, order, name):
    """Nominal plant: eig = eig(A + BK) ∪ {a (n per filtered signal)} ∪ {0}, ρ = max(ρ(A+BK), a)."""
    obs = observers(cutoff_hz=cutoff, order=order)[name]
    a = obs.q_filter.pole
    loop = obs.closed_loop_matrix(MODEL, K)
    n_filter = order if name == "paper" else 2 * order
    lqr = A + np.outer(B, K)
    # det(zI − M) at test points is exact where eigenvalues of a repeated pole are not.
    for z in (1.3 + 0.4j, -0.7 + 1.1j, 2.0):
        expected = np.linalg.det(z * np.eye(2) - lqr) * (z - a) ** n_filter
        expected *= z ** (len(loop) - 2 - n_filter)
        assert np.linalg.det(z * np.eye(len(loop)) - loop) == pytest.approx(expected, rel=1e-9)
    rho = closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, K, obs)
    # An n-fold eigenvalue is computed only to ~(ε ‖M‖)^(1/n).
    assert rho == pytest.approx(max(spectral_radius(lqr), a), abs=1e-2)


def test_deadbeat_with_deadbeat_dob_is_nilpotent_by_hand():
    """Deadbeat K makes A + BK nilpotent; with the DOB the only non-zero modes are at a."""
    k = deadbeat_gain(MODEL)
    assert closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, k) == pytest.approx(
        0.0, abs=1e-6
    )
    obs = VelocityDob(MODEL, 0.3, 1)
    rho = closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, k, obs)
    assert rho == pytest.approx(obs.q_filter.pole, abs=1e-6)


@pytest.mark.parametrize("name", ["paper", "state", "speed"])
def test_loop_matrix_reproduces_the_runtime_observer(name):
    obs = observers()[name]
    plant = HlipModel(z0=0.78, t_ssp=0.39)
    run = simulate_s2s(MODEL, K, 0.0, 25, obs, plant=plant, x0=[0.05, -0.2])
    x, u, n = run.states, run.steps, obs.q_filter.order
    if name == "paper":  # ξ = [x_k, y_{k−1}, y_{k−2}, u_{k−1}, stages], warm after 2 calls
        start, xi = 2, np.r_[x[2], x[1, 1], x[0, 1], u[1], np.zeros(n)]
    else:  # ξ = [x_k, x_{k−1}, u_{k−1}, stages], warm after 1 call
        start, xi = 1, np.r_[x[1], x[0], u[0], np.zeros(2 * n)]
    loop = obs.closed_loop_matrix(plant, K)
    for k in range(start, 25):
        np.testing.assert_allclose(xi[:2], x[k], atol=1e-12)
        xi = loop @ xi


def test_sweep_margin_and_plot(tmp_path):
    obs = observers()["state"]
    ratios = np.linspace(0.5, 1.5, 11)
    sweep = sweep_mismatch(MODEL, K, obs, ratios, ratios)
    assert sweep.radii.shape == (11, 11)
    assert sweep.radii[5, 5] == pytest.approx(
        closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, K, obs)
    )
    # the fast pendulum corner (low z0, long T_SSP) is unstable, the nominal is not
    assert sweep.radii[-1, 0] > 1.0
    assert 0.0 < sweep.stable_box() < 0.5
    assert 0.0 < sweep.stable_fraction < 1.0
    margin = mismatch_margin(MODEL, K, obs)
    low, high = margin.z0_ratio
    assert low < 1.0 < high
    edge = closed_loop_spectral_radius(MODEL, low * MODEL.z0, MODEL.t_ssp, K, obs)
    assert edge == pytest.approx(1.0, abs=1e-6)
    assert margin.t_ssp_ratio[0] < 1.0 < margin.t_ssp_ratio[1]
    path = plot_stability_region(
        tmp_path / "region.png",
        {"no DOB": sweep_mismatch(MODEL, K, None, ratios, ratios), "state DOB": sweep},
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shipped_parameters_keep_30_percent_mismatch_stable():
    # MODEL, K and observers() default to the shipped gait and DobConfig().
    ratios = np.linspace(0.7, 1.3, 13)
    for name in ("state", "speed"):
        sweep = sweep_mismatch(MODEL, K, observers()[name], ratios, ratios)
        assert np.all(sweep.radii < 1.0), name


def test_main_prints_the_shipped_margins_and_writes_the_map(tmp_path, capsys):
    dob_stability.main([str(tmp_path / "map.png")])
    lines = capsys.readouterr().out.splitlines()
    state = make_observer(DobConfig(), MODEL, K)
    rho = closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, K, state)
    assert lines[2].startswith("state DOB ") and f"rho {rho:.3f} " in lines[2]
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert lines[-1] == str(tmp_path / "map.png")



def test_observer_of_another_model_is_refused():
    other = VelocityDob(HlipModel(z0=0.75, t_ssp=0.35), 0.4)
    with pytest.raises(ValueError, match="designed on"):
        closed_loop_spectral_radius(MODEL, MODEL.z0, MODEL.t_ssp, K, other)


def test_target_orbit_is_the_nominal_p1_orbit():
    run = simulate_s2s(MODEL, K, 0.3, 3)
    x_star, u_star = p1_orbit(MODEL, 0.3)
    np.testing.assert_allclose(run.target_state, x_star)
    assert run.target_step == u_star
    np.testing.assert_allclose(run.errors, 0.0, atol=1e-12)
