"""The runtime disturbance observers of ``safewalk.gait.dob``: filter, inverse, interface.

Their disturbance rejection and stability on the linear step-to-step loop are in
``test_dob_stability.py``.
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal
from hypothesis import given
from hypothesis import strategies as st

from dob_reference import q_filter_transfer_function, velocity_transfer_function
from safewalk.config import DobConfig
from safewalk.gait import dob
from safewalk.gait.dob import (
    QFilter,
    StateDob,
    VelocityDob,
    VelocityInverse,
    make_observer,
)
from safewalk.gait.hlip import HlipModel, lqr_gain

MODEL = HlipModel(z0=0.85, t_ssp=0.35)
K = lqr_gain(MODEL, (1.0, 0.5), 4.0)
NYQUIST = 0.5 / MODEL.step_period
C = np.array([0.0, 1.0])
# The observers a [controller.dob] table can ask for.
DESIGNS = {"paper": DobConfig(kind="paper"), "state": DobConfig(kind="state"),
           "speed": DobConfig(kind="state", hold="speed")}

models = st.builds(
    HlipModel,
    z0=st.floats(0.4, 1.2),
    t_ssp=st.floats(0.2, 0.5),
    t_dsp=st.sampled_from([0.0, 0.05, 0.1]),
)
cutoffs = st.floats(0.02, 0.99 * NYQUIST)
orders = st.integers(1, 4)


def observers():
    return {name: make_observer(config, MODEL, K) for name, config in DESIGNS.items()}


# --- Q-filter ----------------------------------------------------------------------------------


@given(cutoffs, orders)
def test_q_filter_unity_dc_gain_stable_poles_relative_degree_one(cutoff, order):
    q = QFilter.from_cutoff(cutoff, MODEL.step_period, order)
    num, den = q_filter_transfer_function(q)
    assert np.polyval(num, 1.0) / np.polyval(den, 1.0) == pytest.approx(1.0, rel=1e-9)
    assert np.all(np.abs(np.roots(den)) < 1.0)
    np.testing.assert_allclose(np.sort(np.roots(den).real), np.full(order, q.pole), atol=1e-3)
    # deg den − deg num = 1 = relative degree of P_n: Q P_n⁻¹ is proper.
    assert (len(den) - 1) - (len(num) - 1) == dob.PLANT_RELATIVE_DEGREE
    assert 0.0 < q.pole < 1.0


def test_q_filter_pole_matches_cutoff():
    q = QFilter.from_cutoff(0.4, 0.35, 2)
    assert q.pole == pytest.approx(math.exp(-2.0 * math.pi * 0.4 * 0.35))
    assert q.order == 2


def test_q_filter_deadbeat_pole_is_a_pure_delay():
    num, den = q_filter_transfer_function(QFilter(0.0, 3))
    # scipy's lfilter with Q(z) = num z⁻¹ / den in ascending powers of z⁻¹ (see test_dob_stability).
    delayed = scipy.signal.lfilter(np.r_[0.0, num], den, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(delayed, [0.0, 1.0, 2.0])
    assert num[0] == 1.0 and np.allclose(den, [1, 0, 0, 0])


# --- nominal plant and its inverse --------------------------------------------------------------


@given(models, st.floats(-3.0, 3.0).map(lambda r: r + 1j))
def test_transfer_function_matches_state_space(model, z):
    num, den = velocity_transfer_function(model)
    direct = C @ np.linalg.solve(z * np.eye(2) - model.A, model.B)
    assert np.polyval(num, z) / np.polyval(den, z) == pytest.approx(direct, rel=1e-9)
    # Zero at the origin (A e₁ = −B) and det A = 1: P_n = b₂ z / (z² − τ z + 1).
    assert abs(num[1]) <= 1e-12 * abs(num[0]) * np.linalg.norm(model.A)
    assert den[2] == pytest.approx(1.0)
    assert num[0] != 0.0  # relative degree exactly 1


@given(
    models,
    st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=20),
    st.floats(-0.2, 0.2),
    st.floats(-1.0, 1.0),
)
def test_inverse_recovers_the_input_one_step_late_from_any_state(model, steps, p0, v0):
    inverse = VelocityInverse.from_model(model)
    x = np.array([p0, v0])
    v = [x[1]]
    for u in steps:
        x = model.A @ x + model.B * u
        v.append(x[1])
    # u_{k−1} is available once y_k is measured: the one-step delay of Q = z⁻¹ Q₀.
    recovered = [inverse(v[k], v[k - 1], v[k - 2]) for k in range(2, len(v))]
    # The open-loop plant grows ~e^{λT} per step: round-off scales with the velocities.
    np.testing.assert_allclose(recovered, steps[1:], atol=1e-12 * (1.0 + np.max(np.abs(v))))


# --- interface ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper", "state"])
def test_preview_does_not_commit_and_reset_restarts(name):
    obs = observers()[name]
    xs = [(0.05, 0.40), (0.06, 0.45), (0.04, 0.38), (0.07, 0.50)]
    first = [obs.correction(x, 0.1) for x in xs]
    obs.reset()
    second = []
    for x in xs:
        peek = obs.preview(x, 0.1)
        assert obs.preview(x, 0.1) == peek
        second.append(obs.correction(x, 0.1))
        assert second[-1] == peek
    assert first == second
    assert first[-1] != 0.0


def test_correction_during_warm_up_is_zero():
    paper, state = VelocityDob(MODEL, 0.4), StateDob(MODEL, K, 0.4)
    assert paper.correction((0.0, 0.3), 0.1) == 0.0
    assert paper.correction((0.0, 0.9), 0.1) == 0.0
    assert state.correction((0.0, 0.3), 0.1) == 0.0
    assert paper.estimate == 0.0 and state.estimate == (0.0, 0.0)


# --- factory ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", DESIGNS)
def test_make_observer_builds_the_configured_observer(name):
    config = dataclasses.replace(DESIGNS[name], cutoff_hz=0.3, order=3)
    obs = make_observer(config, MODEL, K)
    assert type(obs) is (VelocityDob if config.kind == "paper" else StateDob)
    assert obs.model is MODEL
    assert obs.q_filter == QFilter.from_cutoff(0.3, MODEL.step_period, 3)
    if config.kind == "state":
        assert obs.hold == config.hold
        np.testing.assert_array_equal(obs.gain, K)


def test_make_observer_refuses_the_kind_without_an_observer():
    with pytest.raises(ValueError, match=r"controller\.dob\.kind \"off\""):
        make_observer(DobConfig(kind="off"), MODEL, K)


# --- validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("cutoff", [0.0, -0.1, NYQUIST, 3.0, math.nan, math.inf])
def test_bad_cutoff_names_the_parameter(cutoff):
    with pytest.raises(ValueError, match=r"controller\.dob\.cutoff_hz must be in \(0, 1\.43\) Hz"):
        VelocityDob(MODEL, cutoff)


@pytest.mark.parametrize("order", [0, -1, 1.5, True])
def test_bad_order_names_the_parameter(order):
    with pytest.raises(ValueError, match=r"controller\.dob\.order"):
        StateDob(MODEL, K, 0.4, order)


@pytest.mark.parametrize("pole", [1.0, 1.5, -0.1, math.nan])
def test_unstable_or_ringing_pole_is_rejected(pole):
    with pytest.raises(ValueError, match="pole"):
        QFilter(pole)


def test_other_bad_arguments():
    with pytest.raises(ValueError, match=r"controller\.dob\.hold"):
        StateDob(MODEL, K, 0.4, hold="position")
    with pytest.raises(ValueError, match="gain"):
        StateDob(MODEL, [1.0, 2.0, 3.0], 0.4)
    with pytest.raises(ValueError, match="step_period"):
        QFilter.from_cutoff(0.4, 0.0)


