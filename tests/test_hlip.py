import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.gait import hlip
from safewalk.gait.hlip import (
    HlipModel,
    StepPlanner,
    deadbeat_gain,
    lip_flow,
    lqr_gain,
    mid_stance_offset,
    p1_orbit,
    p2_orbit,
    predict_preimpact,
    spectral_radius,
)
from safewalk.geometry import GRAVITY

# A reference gait of public Cassie H-LIP controllers (z0 0.75 m, T_SSP 0.35 s, T_DSP 0.05 s).
REF = HlipModel(z0=0.75, t_ssp=0.35, t_dsp=0.05)


def ssp_matrix(lam: float) -> np.ndarray:
    return np.array([[0.0, 1.0], [lam**2, 0.0]])


def a_b_by_expm(model: HlipModel) -> tuple[np.ndarray, np.ndarray]:
    """Independent oracle: matrix exponential instead of the closed-form cosh/sinh."""
    e = scipy.linalg.expm(ssp_matrix(model.lam) * model.t_ssp)
    return e @ np.array([[1.0, model.t_dsp], [0.0, 1.0]]), e @ np.array([-1.0, 0.0])


def sigma1(model: HlipModel) -> float:
    return model.lam / math.tanh(0.5 * model.lam * model.t_ssp)


def sigma2(model: HlipModel) -> float:
    return model.lam * math.tanh(0.5 * model.lam * model.t_ssp)


# --- model ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"z0": 0.0, "t_ssp": 0.3}, "z0"),
        ({"z0": -1.0, "t_ssp": 0.3}, "z0"),
        ({"z0": math.nan, "t_ssp": 0.3}, "z0"),
        ({"z0": 0.8, "t_ssp": 0.0}, "t_ssp"),
        ({"z0": 0.8, "t_ssp": math.inf}, "t_ssp"),
        ({"z0": 0.8, "t_ssp": 0.3, "t_dsp": -0.01}, "t_dsp"),
        ({"z0": 0.8, "t_ssp": 0.3, "g": 0.0}, "g"),
    ],
)
def test_model_validation_names_the_field(kwargs, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        HlipModel(**kwargs)


def test_model_accepts_zero_dsp():
    assert HlipModel(z0=0.8, t_ssp=0.35).t_dsp == 0.0


def test_model_derived_quantities():
    assert REF.lam == pytest.approx(math.sqrt(GRAVITY / 0.75))
    assert REF.lam == pytest.approx(3.617, abs=5e-4)  # published reference value
    assert REF.step_period == pytest.approx(0.40)


@pytest.mark.parametrize("model", [REF, HlipModel(0.8, 0.35), HlipModel(1.0, 0.4, 0.1, g=9.0)])
def test_a_b_match_matrix_exponential(model):
    a_ref, b_ref = a_b_by_expm(model)
    assert model.A.shape == (2, 2)
    assert model.B.shape == (2,)
    np.testing.assert_allclose(model.A, a_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.B, b_ref, rtol=1e-12, atol=1e-12)


def test_open_loop_eigenvalues_design_oracle():
    eig = np.sort(np.linalg.eigvals(REF.A).real)
    np.testing.assert_allclose(eig, [0.26, 3.86], atol=5e-3)
    # det e^{A_SSP T} = e^{tr A_SSP T} = 1 and the DSP shear has det 1.
    assert np.linalg.det(REF.A) == pytest.approx(1.0)


def test_model_matrices_are_read_only():
    with pytest.raises(ValueError):
        REF.A[0, 0] = 0.0
    with pytest.raises(ValueError):
        REF.B[0] = 0.0


# --- LIP flow ------------------------------------------------------------------------------


@pytest.mark.parametrize("t", [0.0, 0.1, 0.35, -0.2])
def test_lip_flow_matches_matrix_exponential(t):
    lam = REF.lam
    x0 = np.array([0.07, -0.3])
    expected = scipy.linalg.expm(ssp_matrix(lam) * t) @ x0
    p, v = lip_flow(x0[0], x0[1], t, lam)
    np.testing.assert_allclose([p, v], expected, rtol=1e-12, atol=1e-14)


def test_lip_flow_broadcasts_and_conserves_orbital_energy():
    lam = 3.5
    p0 = np.array([0.1, -0.05, 0.0])
    v0 = np.array([0.2, 0.4, -0.3])
    t = np.linspace(0.0, 0.5, 7)[:, None]
    p, v = lip_flow(p0, v0, t, lam)
    assert p.shape == v.shape == (7, 3)
    # Orbital energy v² − λ² p² is invariant along LIP trajectories.
    energy0 = np.broadcast_to(v0**2 - lam**2 * p0**2, p.shape)
    np.testing.assert_allclose(v**2 - lam**2 * p**2, energy0)
    # The array path agrees with the scalar fast path element by element.
    p_scalar, v_scalar = lip_flow(float(p0[1]), float(v0[1]), float(t[3, 0]), lam)
    assert (p[3, 1], v[3, 1]) == (pytest.approx(p_scalar, rel=1e-14), pytest.approx(v_scalar))


def test_lip_flow_forward_then_back_is_identity():
    p, v = lip_flow(0.05, 0.6, 0.3, 3.2)
    p_back, v_back = lip_flow(p, v, -0.3, 3.2)
    assert (p_back, v_back) == (pytest.approx(0.05), pytest.approx(0.6))


def test_predict_preimpact_clamps_negative_time():
    lam = REF.lam
    assert predict_preimpact(0.02, 0.3, -0.05, lam) == (0.02, 0.3)
    assert predict_preimpact(0.02, 0.3, 0.1, lam) == lip_flow(0.02, 0.3, 0.1, lam)
    p, _ = predict_preimpact(0.02, 0.3, np.array([-0.1, 0.0, 0.1]), lam)
    np.testing.assert_allclose(p[:2], 0.02)
    assert p[2] == pytest.approx(lip_flow(0.02, 0.3, 0.1, lam)[0])
    assert StepPlanner.predict_preimpact is predict_preimpact


# --- gains ---------------------------------------------------------------------------------


def test_spectral_radius():
    rotation = np.array([[0.0, -1.0], [1.0, 0.0]])  # eigenvalues ±i
    assert spectral_radius(0.5 * rotation) == pytest.approx(0.5)
    assert spectral_radius(np.diag([0.2, -3.0])) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="square"):
        spectral_radius(np.ones((2, 3)))


def test_deadbeat_gain_oracle_and_nilpotent_closed_loop():
    k = deadbeat_gain(REF)
    np.testing.assert_allclose(k, [1.0, 0.374], atol=5e-4)  # published reference value
    closed = REF.A + np.outer(REF.B, k)
    np.testing.assert_allclose(closed @ closed, np.zeros((2, 2)), atol=1e-12)


def riccati_by_iteration(a, b, q, r, iterations=500):
    """Independent oracle: value iteration of the Riccati difference equation."""
    p = np.zeros((2, 2))
    b = b.reshape(2, 1)
    for _ in range(iterations):
        gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ gain)
    return -np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()


def test_lqr_gain_design_oracle():
    k = lqr_gain(REF)
    # Public controllers quote K ≈ [0.95, 0.32]; the exact value is [0.9528, 0.3230].
    np.testing.assert_allclose(k, [0.95, 0.32], atol=5e-3)
    np.testing.assert_allclose(k, riccati_by_iteration(REF.A, REF.B, np.diag([1.0, 0.5]), 4.0))
    assert spectral_radius(REF.A + np.outer(REF.B, k)) < 1.0


def test_lqr_gain_other_weights_match_value_iteration():
    k = lqr_gain(REF, q=(1.0, 1.0), r=20.0)
    np.testing.assert_allclose(k, riccati_by_iteration(REF.A, REF.B, np.eye(2), 20.0))


def test_lqr_gain_rejects_non_schur_closed_loop(monkeypatch):
    monkeypatch.setattr(hlip.scipy.linalg, "solve_discrete_are", lambda *args: np.zeros((2, 2)))
    with pytest.raises(ValueError, match="Schur"):
        lqr_gain(REF)


@pytest.mark.parametrize(("q", "r"), [((1.0, -0.1), 4.0), ((1.0,), 4.0), ((1.0, 0.5), 0.0)])
def test_lqr_gain_rejects_bad_weights(q, r):
    with pytest.raises(ValueError, match="lqr_gain"):
        lqr_gain(REF, q=q, r=r)


@settings(max_examples=40, deadline=None)
@given(
    z0=st.floats(0.4, 1.2),
    t_ssp=st.floats(0.15, 0.6),
    t_dsp=st.floats(0.0, 0.2),
)
def test_gains_stabilise_any_reasonable_gait(z0, t_ssp, t_dsp):
    model = HlipModel(z0, t_ssp, t_dsp)
    assert spectral_radius(model.A + np.outer(model.B, deadbeat_gain(model))) < 1e-6
    assert spectral_radius(model.A + np.outer(model.B, lqr_gain(model))) < 1.0


# --- orbits --------------------------------------------------------------------------------


def test_p1_orbit_design_oracle():
    x_star, u_star = p1_orbit(REF, 0.5)
    assert u_star == pytest.approx(0.20)
    np.testing.assert_allclose(x_star, [0.086, 0.556], atol=5e-4)


@pytest.mark.parametrize("model", [REF, HlipModel(0.8, 0.35), HlipModel(0.9, 0.3, 0.15)])
@pytest.mark.parametrize("velocity", [-0.3, 0.0, 0.7])
def test_p1_orbit_closed_form(model, velocity):
    # Symmetric SSP: v* = σ1 p*, and the step covers 2p* plus the DSP coast v* T_DSP.
    x_star, u_star = p1_orbit(model, velocity)
    p_star = u_star / (2.0 + model.t_dsp * sigma1(model))
    np.testing.assert_allclose(x_star, [p_star, sigma1(model) * p_star], atol=1e-12)
    np.testing.assert_allclose(model.A @ x_star + model.B * u_star, x_star, atol=1e-12)


def simulate_step(model: HlipModel, x_pre: np.ndarray, u: float):
    """Integrate one hybrid step numerically: impact, DSP (p̈ = 0), SSP (p̈ = λ²p).

    Returns the pre-impact state at the end and the time integral of the velocity.
    """
    p = x_pre[0] - u
    v = x_pre[1]
    travelled = v * model.t_dsp
    p += travelled
    lam2 = model.lam**2

    def rhs(_t, y):
        return [y[1], lam2 * y[0], y[1]]  # y[2] accumulates ∫ v dt

    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, model.t_ssp), [p, v, 0.0], rtol=1e-11, atol=1e-13, method="DOP853"
    )
    p_end, v_end, ssp_travel = sol.y[:, -1]
    return np.array([p_end, v_end]), travelled + ssp_travel


@pytest.mark.parametrize("velocity", [0.5, -0.2])
def test_p1_orbit_average_velocity_by_integration(velocity):
    x_star, u_star = p1_orbit(REF, velocity)
    x_next, travelled = simulate_step(REF, x_star, u_star)
    np.testing.assert_allclose(x_next, x_star, atol=1e-9)
    assert travelled / REF.step_period == pytest.approx(velocity, rel=1e-8)


@pytest.mark.parametrize("model", [REF, HlipModel(0.8, 0.35)])
@pytest.mark.parametrize(("velocity", "width"), [(0.0, 0.27), (0.15, 0.3), (-0.1, 0.2)])
def test_p2_orbit_two_step_closure(model, velocity, width):
    x_a, x_b, u_a, u_b = p2_orbit(model, velocity, width)
    t = model.step_period
    assert (u_a, u_b) == (pytest.approx(velocity * t + width), pytest.approx(velocity * t - width))
    np.testing.assert_allclose(model.A @ x_a + model.B * u_a, x_b, atol=1e-12)
    np.testing.assert_allclose(model.A @ x_b + model.B * u_b, x_a, atol=1e-12)
    # By linearity the mean of the two states is the P1 orbit of the same velocity.
    x_star, _ = p1_orbit(model, velocity)
    np.testing.assert_allclose(0.5 * (x_a + x_b), x_star, atol=1e-12)
    # The hybrid flow integrated numerically closes the same two-step cycle.
    x_mid, _ = simulate_step(model, x_a, u_a)
    x_end, _ = simulate_step(model, x_mid, u_b)
    np.testing.assert_allclose(x_mid, x_b, atol=1e-9)
    np.testing.assert_allclose(x_end, x_a, atol=1e-9)


@pytest.mark.parametrize("model", [REF, HlipModel(0.8, 0.35)])
def test_p2_orbit_in_place_closed_form_and_sides(model):
    width = 0.27
    x_a, x_b, _, _ = p2_orbit(model, 0.0, width)
    # Before the left foot's step the COM is left of the right stance foot and moving left.
    p_a = width / (2.0 + model.t_dsp * sigma2(model))
    np.testing.assert_allclose(x_a, [p_a, sigma2(model) * p_a], atol=1e-12)
    np.testing.assert_allclose(x_b, -x_a, atol=1e-12)


def test_mid_stance_offset_design_closed_form():
    model = HlipModel(0.80, 0.35)  # T_DSP = 0, as the shipped gait (docs/design.md §5.7)
    width = 0.27
    expected = -(width / 2.0) / math.cosh(0.5 * model.lam * model.t_ssp)
    assert mid_stance_offset(model, width) == pytest.approx(expected, rel=1e-12)


def test_mid_stance_offset_with_dsp_is_the_turning_point():
    width = 0.3
    offset = mid_stance_offset(REF, width)
    expected = -width / ((2.0 + REF.t_dsp * sigma2(REF)) * math.cosh(0.5 * REF.lam * REF.t_ssp))
    assert offset == pytest.approx(expected, rel=1e-12)
    # Flowing half a stance forward from rest at the offset reaches the pre-impact x_b.
    _, x_b, _, _ = p2_orbit(REF, 0.0, width)
    np.testing.assert_allclose(lip_flow(offset, 0.0, 0.5 * REF.t_ssp, REF.lam), x_b, atol=1e-12)


# --- step planner --------------------------------------------------------------------------


def test_step_planner_law():
    planner = StepPlanner(REF, np.array([0.9, 0.3]))
    u = planner.step(np.array([0.1, 0.6]), np.array([0.08, 0.5]), 0.2)
    assert u == pytest.approx(0.2 + 0.9 * 0.02 + 0.3 * 0.1)
    assert isinstance(u, float)


def test_step_planner_rejects_bad_gain():
    with pytest.raises(ValueError, match="gain"):
        StepPlanner(REF, np.array([1.0, 0.3, 0.0]))


def run_closed_loop(planner: StepPlanner, x0, x_star, u_star: float, n: int) -> np.ndarray:
    """Errors ‖x_k − x*‖ of the S2S map driven by the planner, for k = 1 … n."""
    x = np.array(x0, dtype=float)
    errors = []
    for _ in range(n):
        u = planner.step(x, x_star, u_star)
        x = REF.A @ x + REF.B * u
        errors.append(np.linalg.norm(x - x_star))
    return np.array(errors)


def test_step_planner_deadbeat_reaches_orbit_in_two_steps():
    x_star, u_star = p1_orbit(REF, 0.4)
    planner = StepPlanner(REF, deadbeat_gain(REF))
    errors = run_closed_loop(planner, x_star + np.array([0.05, -0.2]), x_star, u_star, 3)
    assert errors[0] > 1e-3
    np.testing.assert_allclose(errors[1:], 0.0, atol=1e-12)


def test_step_planner_lqr_converges_at_spectral_rate():
    x_star, u_star = p1_orbit(REF, 0.4)
    k = lqr_gain(REF)
    rho = spectral_radius(REF.A + np.outer(REF.B, k))
    x0 = x_star + np.array([0.05, -0.2])
    errors = run_closed_loop(StepPlanner(REF, k), x0, x_star, u_star, 21)
    assert errors[-1] < 1e-8
    # The closed-loop eigenvalues are a complex pair, so the per-step ratio oscillates; its
    # geometric mean over many steps tends to the spectral radius.
    assert (errors[-1] / errors[0]) ** (1 / 20) == pytest.approx(rho, rel=0.1)
    # Without feedback the same error grows like the unstable eigenvalue (≈ 3.86).
    x0 = x_star + np.array([0.0, 0.01])
    open_loop = run_closed_loop(StepPlanner(REF, np.zeros(2)), x0, x_star, u_star, 3)
    assert open_loop[-1] > 10 * open_loop[0]


@pytest.mark.parametrize("accel", [-1.5, 0.0, 0.8])
def test_forced_preimpact_solves_the_forced_lip(accel):
    # ẍ = λ² x + a integrated finely against the closed form.
    from safewalk.gait.hlip import predict_preimpact_forced

    lam, p, v, t = 3.4, 0.05, 0.2, 0.3
    x, xd, dt = p, v, 1e-5
    for _ in range(round(t / dt)):
        xdd = lam * lam * x + accel
        x, xd = x + xd * dt + 0.5 * xdd * dt * dt, xd + xdd * dt
    p_pre, v_pre = predict_preimpact_forced(p, v, accel, t, lam)
    assert (p_pre, v_pre) == pytest.approx((x, xd), abs=1e-4)
    if accel == 0.0:
        assert (p_pre, v_pre) == pytest.approx(predict_preimpact(p, v, t, lam))
