import numpy as np
import pytest

from safewalk.estimation.online import OnlineEstimator, RobotSignals

MASS, LAM = 33.3, 3.4


def _feed(est, t, com, com_vel, pivot):
    still = np.zeros((1, 3))
    return est.update(RobotSignals(t, com, com_vel, pivot, 0.0, np.array([-5.0, 0.0])),
                      np.array([[1.0, 0.0, 0.15]]), still, np.array([[0.15, 0.15]]))


def test_centroidal_force_is_zero_on_the_nominal_pendulum():
    est = OnlineEstimator(MASS, LAM, [0.5])
    pivot = np.zeros(2)
    dt = 1e-3
    # Exact LIP motion p(t) = p0 cosh(λt): the pendulum's own ground force explains c̈, so the
    # estimated external force tends to zero once the filter has settled.
    for k in range(400):
        t = k * dt
        p = 0.02 * np.cosh(LAM * t)
        v = 0.02 * LAM * np.sinh(LAM * t)
        _feed(est, t, np.array([p, 0.0, 0.85]), np.array([v, 0.0, 0.0]), pivot)
    f = est.force_cm
    assert abs(f[0]) < 0.05 * MASS * LAM**2 * 0.02 * np.cosh(LAM * 0.4)
    assert abs(f[2]) < 1e-6


def test_an_unexplained_push_shows_up_as_a_force_on_the_box():
    est = OnlineEstimator(MASS, LAM, [0.5])
    dt = 1e-3
    accel = -0.6  # the COM decelerates although it sits over the pivot: something pushes back
    for k in range(500):
        t = k * dt
        _feed(est, t, np.array([0.0, 0.0, 0.85]), np.array([accel * t, 0.0, 0.0]), np.zeros(2))
    # Force on the box, along +x.
    np.testing.assert_allclose(est.force_cm[0], -MASS * accel, rtol=0.05)


def test_impedance_force_balances_the_pd_torque_and_blends():
    est = OnlineEstimator(MASS, LAM, [0.5], gamma=0.25)
    jac = np.hstack((np.diag([0.5, 1.0, 2.0]), np.zeros((3, 2))))
    tau = np.array([1.0, 2.0, 3.0, 0.0, 0.0])
    signals = RobotSignals(0.0, np.array([0.0, 0.0, 0.85]), np.zeros(3), np.zeros(2), 0.0,
                           np.array([-5.0, 0.0]), jac, tau)
    est.update(signals, np.array([[1.0, 0.0, 0.15]]), np.zeros((1, 3)), np.array([[0.15, 0.15]]))
    # Jᵀ f = τ on the leg's joints: f = (J Jᵀ)⁻¹ J τ.
    np.testing.assert_allclose(est.force_imp, [2.0, 2.0, 1.5])
    np.testing.assert_allclose(est.force, 0.25 * est.force_cm + 0.75 * est.force_imp)


def test_no_samples_gives_unknown_masses_and_keeps_the_box_first():
    est = OnlineEstimator(MASS, LAM, [0.5, 0.5])
    estimates = est.finish_box(0)
    assert all(not e.known for e in estimates.by_method.values())
    assert not estimates.best.known
    assert set(est.order) == {0, 1}


def test_residual_recovers_a_known_contact_force():
    from safewalk.estimation.online import contact_force_from_residual

    rng = np.random.default_rng(4)
    n = 12
    a = rng.normal(size=(n, n))
    mass = a @ a.T + n * np.eye(n)
    qacc, bias, applied = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    constraints = rng.normal(size=(5, n))
    foot = rng.normal(size=(3, n))
    f_true = np.array([30.0, -12.0, 4.0])
    lam = rng.normal(size=5)
    # Choose the applied forces so that M q̈ + c = applied + J_hᵀ λ + J_footᵀ f holds.
    applied = mass @ qacc + bias - constraints.T @ lam - foot.T @ f_true
    f = contact_force_from_residual(mass, qacc, bias, applied, constraints, foot)
    np.testing.assert_allclose(f, f_true, atol=1e-9)


def test_the_filter_differentiates_a_ramp_and_hands_out_fresh_arrays():
    from safewalk.estimation.online import DerivativeFilter

    filt = DerivativeFilter(2, cutoff_hz=20.0)
    filt.update(0.0, np.array([0.0, 0.0]))
    np.testing.assert_array_equal(filt.derivative, [0.0, 0.0])  # one sample: no rate yet
    kept = []
    for k in range(1, 400):
        t = 1e-3 * k
        filt.update(t, np.array([2.0 * t, -t]))
        kept.append(filt.derivative)
    np.testing.assert_allclose(kept[-1], [2.0, -1.0], rtol=1e-6)
    # The first step sees α of the jump, and later samples do not overwrite it (the recorder
    # keeps views of these arrays).
    alpha = 1e-3 / (filt.tau + 1e-3)
    np.testing.assert_allclose(kept[0], [2.0 * alpha, -alpha], rtol=1e-12)
    filt.update(0.399, np.array([5.0, 5.0]))  # no time step: nothing changes
    np.testing.assert_array_equal(filt.derivative, kept[-1])


def test_tick_forces_are_the_papers_formulas():
    from safewalk.estimation.force import blend, centroidal_interaction_force
    from safewalk.estimation.online import impedance_force_nb, interaction_forces_nb

    rng = np.random.default_rng(5)
    for _ in range(50):
        com, pivot, acc = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3)
        jac, tau = rng.normal(size=(3, 5)), rng.normal(size=5)
        f_imp = impedance_force_nb(jac, tau)
        np.testing.assert_allclose(jac @ jac.T @ f_imp, jac @ tau, atol=1e-9)
        f_cm, f_paper = interaction_forces_nb(MASS * LAM**2, MASS, 9.81, 0.3, com, pivot, acc,
                                              f_imp)
        ground = [MASS * LAM**2 * (com[0] - pivot[0]), MASS * LAM**2 * (com[1] - pivot[1]),
                  MASS * 9.81]
        np.testing.assert_array_equal(f_cm, centroidal_interaction_force(MASS, acc, ground))
        np.testing.assert_array_equal(f_paper, blend(f_cm, f_imp, 0.3))
    singular = np.zeros((3, 5))
    assert np.isnan(impedance_force_nb(singular, np.ones(5))).all()
    with pytest.raises(ValueError, match="f_imp contains NaN"):
        interaction_forces_nb(1.0, MASS, 9.81, 0.5, com, pivot, acc, np.full(3, np.nan))
    with pytest.raises(ValueError, match="com_acc contains NaN"):
        interaction_forces_nb(1.0, MASS, 9.81, 0.5, com, pivot, np.full(3, np.nan), f_imp)


def test_proximity_is_the_gap_to_the_footprint_and_the_box_speed():
    from safewalk.estimation.online import foot_box_proximity_nb

    positions = np.array([[1.0, 0.0, 0.15], [3.0, 1.0, 0.15]])
    half = np.array([[0.15, 0.15], [0.2, 0.1]])
    velocities = np.array([[0.0, 0.0, 0.0], [0.3, -0.4, 0.1]])
    # 0.05 m short of box 0's back face, level with it sideways.
    assert foot_box_proximity_nb(np.array([0.8, 0.1]), positions, half, velocities, 0) == (
        pytest.approx(0.05), 0.0)
    # Off a corner of box 1 by (0.3, 0.4): 0.5 m; the box moves at 0.5 m/s horizontally.
    distance, speed = foot_box_proximity_nb(np.array([3.5, 1.5]), positions, half,
                                            velocities, 1)
    assert distance == pytest.approx(0.5) and speed == pytest.approx(0.5)
    assert foot_box_proximity_nb(np.array([3.1, 1.0]), positions, half, velocities, 1)[0] == 0.0
    with pytest.raises(ValueError, match="box index"):
        foot_box_proximity_nb(np.zeros(2), positions, half, velocities, 2)


def test_residual_force_is_the_least_squares_of_numpys_qr():
    from safewalk.estimation.online import contact_force_from_residual

    rng = np.random.default_rng(6)
    n, m = 20, 8
    mass = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    qacc, bias, applied = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    constraints, foot = rng.normal(size=(m, n)), rng.normal(size=(3, n))
    foot[2] = foot[0]  # a rank-deficient foot Jacobian: lstsq's minimum-norm answer
    q, _ = np.linalg.qr(constraints.T, mode="complete")
    basis = q[:, m:]
    expected = np.linalg.lstsq((foot @ basis).T, basis.T @ (mass @ qacc + bias - applied),
                               rcond=1e-4)[0]
    f = contact_force_from_residual(mass, qacc, bias, applied, constraints, foot)
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12)
    assert f[0] == pytest.approx(f[2])
