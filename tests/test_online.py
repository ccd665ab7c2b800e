import numpy as np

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
