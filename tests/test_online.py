import numpy as np

from safewalk.estimation.online import OnlineEstimator

MASS, LAM = 33.3, 3.4


def _feed(est, t, com, com_vel, pivot):
    still = np.zeros((1, 3))
    return est.update(t, com, com_vel, pivot, 0.0, np.array([-5.0, 0.0]),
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
        f = _feed(est, t, np.array([p, 0.0, 0.85]), np.array([v, 0.0, 0.0]), pivot)
    assert abs(f[0]) < 0.05 * MASS * LAM**2 * 0.02 * np.cosh(LAM * 0.4)
    assert abs(f[2]) < 1e-6


def test_an_unexplained_push_shows_up_as_a_force_on_the_box():
    est = OnlineEstimator(MASS, LAM, [0.5])
    dt = 1e-3
    accel = -0.6  # the COM decelerates although it sits over the pivot: something pushes back
    for k in range(500):
        t = k * dt
        f = _feed(est, t, np.array([0.0, 0.0, 0.85]), np.array([accel * t, 0.0, 0.0]),
                  np.zeros(2))
    np.testing.assert_allclose(f[0], -MASS * accel, rtol=0.05)  # force on the box, along +x


def test_no_samples_gives_unknown_masses_and_keeps_the_box_first():
    est = OnlineEstimator(MASS, LAM, [0.5, 0.5])
    estimates = est.finish_box(0)
    assert all(not e.known for e in estimates.by_method.values())
    assert not estimates.best.known
    assert set(est.order) == {0, 1}
