"""Mass estimators against closed-form synthetic pushes ."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.estimation.mass import (
    ESTIMATORS,
    MassEstimate,
    batch_estimate,
    estimate_from_samples,
    impulse_momentum_estimate,
    paper_estimate,
    static_lower_bound,
)
from safewalk.estimation.samples import ContactWindow, smooth
from safewalk.estimation.subsample import subsample_counts
from safewalk.geometry import GRAVITY as G

DT = 5e-4


def sliding_push(m, mu, rng, n=2000, dt=DT, t0=0.0):
    """A box sliding along a curving path, and the force that makes it do so.

    Speed and heading are smooth closed-form functions of time, so v and a are exact. The
    force on the box follows from Newton with Coulomb friction written from scratch: the
    floor's normal force is N = m g − f_z (f_z < 0 presses down), friction −μ N v̂, so
    f_xy = m a + μ (m g − f_z) v̂. f_z swings between −25 N (pressing) and +5 N (lifting).
    """
    t = t0 + np.arange(n) * dt
    th0 = rng.uniform(-np.pi, np.pi)
    w1, w2, w3 = 2 * np.pi * 1.3, 2 * np.pi * 0.7, 2 * np.pi * 1.9
    speed = 0.3 + 0.12 * np.sin(w1 * t)
    dspeed = 0.12 * w1 * np.cos(w1 * t)
    heading = th0 + 0.3 * np.sin(w2 * t)
    dheading = 0.3 * w2 * np.cos(w2 * t)
    e = np.column_stack([np.cos(heading), np.sin(heading)])
    e_perp = np.column_stack([-np.sin(heading), np.cos(heading)])
    v = speed[:, None] * e
    a = dspeed[:, None] * e + (speed * dheading)[:, None] * e_perp
    fz = -10.0 + 15.0 * np.sin(w3 * t)
    normal = m * G - fz
    assert np.all(normal > 0)
    fxy = m * a + mu * normal[:, None] * e
    return t, np.column_stack([fxy, fz]), v, a


def estimate(method, f, v, a, mu):
    """The registered estimator ``method`` on samples DT apart, as the controller runs it."""
    return estimate_from_samples(ContactWindow(DT * np.arange(len(f)), f, v, a), mu, method)



@pytest.mark.parametrize("method", ESTIMATORS)
@pytest.mark.parametrize("seed", range(4))
def test_noise_free_recovers_mass_within_one_percent(method, seed):
    rng = np.random.default_rng(seed)
    m, mu = rng.uniform(2.0, 30.0), rng.uniform(0.3, 0.6)
    _, f, v, a = sliding_push(m, mu, rng)
    est = estimate(method, f, v, a, mu)
    assert est.known and est.method == method
    assert est.mass_kg == pytest.approx(m, rel=0.01)
    assert est.n_samples > 1000
    assert est.std_kg is not None and est.std_kg < 0.01 * m


def test_vertical_force_sign_pressing_down_adds_friction():
    # Constant-speed slide along +x with the foot pressing down by P: the push balances
    # friction on the weight plus the press, μ (m g + P).
    m, mu, p, n = 10.0, 0.5, 40.0, 200
    v = np.tile([0.3, 0.0], (n, 1))
    a = np.zeros((n, 2))
    f = np.tile([mu * (m * G + p), 0.0, -p], (n, 1))
    for method in ESTIMATORS:
        assert estimate(method, f, v, a, mu).mass_kg == pytest.approx(m, rel=1e-9)
    # Ignoring f_z would read the press as mass.
    assert batch_estimate(f * [1, 1, 0], v, a, mu).mass_kg == pytest.approx(m + p / G)


@given(
    m=st.floats(2.0, 30.0),
    mu=st.floats(0.3, 0.6),
    seed=st.integers(0, 2**32 - 1),
)
@settings(max_examples=30, deadline=None)
def test_property_random_masses(m, mu, seed):
    rng = np.random.default_rng(seed)
    _, f, v, a = sliding_push(m, mu, rng, n=400)
    for method in ESTIMATORS:
        assert estimate(method, f, v, a, mu).mass_kg == pytest.approx(m, rel=0.01)


def noisy(f, v, a, rng, sigma_a=10.0, sigma_v=0.0035, sigma_f=5.0):
    return (
        f + rng.normal(0.0, sigma_f, f.shape),
        v + rng.normal(0.0, sigma_v, v.shape),
        a + rng.normal(0.0, sigma_a, a.shape),
    )


@pytest.mark.parametrize("seed", range(6))
def test_noise_degrades_gracefully(seed):
    """White noise σ_a = 10 m/s² (σ_v 3.5 mm/s, σ_f 5 N), smoothed at 5 Hz for the fits."""
    rng = np.random.default_rng(100 + seed)
    m, mu = rng.uniform(2.0, 30.0), rng.uniform(0.3, 0.6)
    _, f, v, a = sliding_push(m, mu, rng)
    fn, vn, an = noisy(f, v, a, rng)
    fs, vs, as_ = (smooth(x, DT, 5.0) for x in (fn, vn, an))

    batch = batch_estimate(fs, vs, as_, mu)
    impulse = impulse_momentum_estimate(fn, vn, DT, mu)
    paper_raw = paper_estimate(fn, vn, an, mu)
    err = {k: abs(e.mass_kg / m - 1.0) for k, e in (("b", batch), ("i", impulse), ("p", paper_raw))}
    assert err["b"] < 0.15
    assert err["i"] < 0.03
    # The per-sample average on raw signals is the worst (30–45 % low in MuJoCo, docs/design.md §3).
    assert err["p"] > max(err["b"], err["i"])


def test_batch_with_acceleration_from_smoothed_velocity_is_accurate():
    # The realistic case: the acceleration is differentiated from the measured velocity, so
    # its noise (σ ≈ 10 m/s² raw) is high-pass and the low-pass removes nearly all of it.
    rng = np.random.default_rng(7)
    m, mu = 12.0, 0.45
    t, f, v, _ = sliding_push(m, mu, rng)
    fn = f + rng.normal(0.0, 5.0, f.shape)
    vn = v + rng.normal(0.0, 0.0035, v.shape)
    assert np.std(np.diff(vn - v, axis=0) / DT) > 8.0
    window = ContactWindow(t, fn, vn)
    est = estimate_from_samples(window, mu, "batch", cutoff_hz=5.0)
    assert est.mass_kg == pytest.approx(m, rel=0.02)


def test_paper_estimator_discards_impact_peaks():
    rng = np.random.default_rng(3)
    m, mu = 8.0, 0.5
    _, f, v, a = sliding_push(m, mu, rng)
    spiked = f.copy()
    spiked[::100] *= 10.0  # 1 % of samples: impacts the model does not explain
    assert paper_estimate(spiked, v, a, mu).mass_kg == pytest.approx(m, rel=0.01)
    assert paper_estimate(spiked, v, a, mu, peak_quantile=None).mass_kg > 1.05 * m


def test_paper_estimator_averages_first_n_est_samples():
    rng = np.random.default_rng(4)
    m, mu = 6.0, 0.4
    _, f, v, a = sliding_push(m, mu, rng)
    # The second half is generated for twice the mass: only the first 500 samples count.
    _, f2, _, _ = sliding_push(2 * m, mu, np.random.default_rng(4))
    f[1000:] = f2[1000:]
    est = paper_estimate(f, v, a, mu, n_est=500)
    assert est.n_samples == 500
    assert est.mass_kg == pytest.approx(m, rel=1e-6)
    assert paper_estimate(f, v, a, mu, peak_quantile=None).mass_kg == pytest.approx(1.5 * m)


def test_estimators_ignore_still_and_force_free_samples():
    rng = np.random.default_rng(5)
    m, mu = 9.0, 0.5
    _, f, v, a = sliding_push(m, mu, rng, n=1000)
    # Prepend a static push and append a coast with the foot gone (a = −μ g v̂, f = 0).
    still_f = np.tile([20.0, 0.0, -5.0], (200, 1))
    coast_v = np.tile(v[-1], (200, 1))
    coast_a = -mu * G * coast_v / np.linalg.norm(coast_v, axis=1, keepdims=True) + 3.0
    f_all = np.vstack([still_f, f, np.zeros((200, 3))])
    v_all = np.vstack([np.zeros((200, 2)), v, coast_v])
    a_all = np.vstack([np.zeros((200, 2)), a, coast_a])
    for method in ("paper", "batch"):
        est = estimate(method, f_all, v_all, a_all, mu)
        assert est.mass_kg == pytest.approx(m, rel=0.01)
        assert est.n_samples <= 1000


def test_impulse_skips_recording_gaps():
    # Two pushes 2 s apart concatenated into one window: Δv across the gap is not an impulse.
    rng = np.random.default_rng(6)
    m, mu = 14.0, 0.35
    t1, f1, v1, _ = sliding_push(m, mu, rng, n=800)
    t2, f2, v2, _ = sliding_push(m, mu, rng, n=800, t0=3.0)
    window = ContactWindow(np.r_[t1, t2], np.vstack([f1, f2]), np.vstack([v1, v2]))
    est = estimate_from_samples(window, mu, "impulse")
    assert est.mass_kg == pytest.approx(m, rel=0.01)
    assert est.n_samples == 1600
    # With uniform time assumed the gap would be integrated over and spoil the estimate.
    naive = impulse_momentum_estimate(window.f, window.v, DT, mu)
    assert abs(naive.mass_kg / m - 1.0) > 0.01


def test_impulse_std_reflects_noise():
    rng = np.random.default_rng(8)
    m, mu = 10.0, 0.5
    _, f, v, a = sliding_push(m, mu, rng)
    clean = impulse_momentum_estimate(f, v, DT, mu)
    fn, vn, _ = noisy(f, v, a, rng, sigma_f=40.0)
    rough = impulse_momentum_estimate(fn, vn, DT, mu)
    assert rough.std_kg > 100 * clean.std_kg
    assert abs(rough.mass_kg - m) < 5 * rough.std_kg


def test_batch_std_is_least_squares_standard_error():
    # y = m φ + white noise of known σ on y: the reported std must match σ / sqrt(Σ φᵀφ).
    rng = np.random.default_rng(9)
    m, mu, n, sigma = 7.0, 0.5, 4000, 3.0
    _, f, v, a = sliding_push(m, mu, rng, n=n)
    vhat = v / np.linalg.norm(v, axis=1, keepdims=True)
    phi = a + mu * G * vhat
    fn = f.copy()
    fn[:, :2] += rng.normal(0.0, sigma, (n, 2))
    est = batch_estimate(fn, v, a, mu)
    assert est.std_kg == pytest.approx(sigma / np.sqrt(np.sum(phi * phi)), rel=0.05)


class TestStaticLowerBound:
    def test_closed_form(self):
        # A box held by static friction under a push F while the foot presses down by P.
        mu, push, press = 0.5, 30.0, 10.0
        f = np.tile([push * np.cos(0.7), push * np.sin(0.7), -press], (50, 1))
        v = np.zeros((50, 2))
        bound = static_lower_bound(f, v, mu)
        assert bound == pytest.approx((push - mu * press) / (mu * G))

    def test_bound_never_exceeds_a_held_box_mass_and_is_tight_at_breakaway(self):
        rng = np.random.default_rng(0)
        m, mu = 15.0, 0.4
        fz = rng.uniform(-30.0, 20.0, 300)
        ratio = rng.uniform(0.0, 1.0, 300)  # share of the friction limit used
        fxy = ratio * mu * (m * G - fz)
        theta = rng.uniform(-np.pi, np.pi, 300)
        f = np.column_stack([fxy * np.cos(theta), fxy * np.sin(theta), fz])
        v = rng.normal(0.0, 0.001, (300, 3))
        bound = static_lower_bound(f, v, mu)
        assert bound <= m
        assert bound == pytest.approx(m * ratio.max(), rel=0.05)

    def test_moving_box_or_no_force_gives_none(self):
        f = np.tile([10.0, 0.0, 0.0], (10, 1))
        assert static_lower_bound(f, np.tile([0.1, 0.0], (10, 1)), 0.5) is None
        assert static_lower_bound(np.zeros((10, 3)), np.zeros((10, 2)), 0.5) is None
        assert static_lower_bound(np.zeros((0, 3)), np.zeros((0, 2)), 0.5) is None
        assert static_lower_bound(f, np.zeros((10, 2)), 0.0) is None

    def test_light_touch_clips_at_zero(self):
        f = np.tile([1.0, 0.0, -20.0], (5, 1))
        assert static_lower_bound(f, np.zeros((5, 2)), 0.5) == 0.0


class TestUnknown:
    def _call_all(self, f, v, a, mu=0.5):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return [estimate(method, f, v, a, mu) for method in ESTIMATORS]

    def test_no_samples(self):
        for est in self._call_all(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 2))):
            assert not est.known and est.mass_kg is None and est.std_kg is None
            assert est.n_samples == 0

    def test_empty_lists(self):
        for est in self._call_all([], [], []):
            assert not est.known

    def test_all_zero_force(self):
        v = np.tile([0.3, 0.0], (100, 1))
        for est in self._call_all(np.zeros((100, 3)), v, np.zeros((100, 2))):
            assert not est.known

    def test_box_never_slid(self):
        f = np.tile([10.0, 0.0, 0.0], (100, 1))
        for est in self._call_all(f, np.zeros((100, 2)), np.zeros((100, 2))):
            assert not est.known

    def test_vanishing_regressor(self):
        # Frictionless floor and constant velocity: φ = a = 0 carries no information.
        f = np.tile([10.0, 0.0, 0.0], (100, 1))
        v = np.tile([0.3, 0.0], (100, 1))
        for est in self._call_all(f, v, np.zeros((100, 2)), mu=0.0):
            assert not est.known

    def test_back_and_forth_cancels_direction(self):
        f = np.tile([10.0, 0.0, 0.0], (100, 1))
        v = np.vstack([np.tile([0.3, 0.0], (50, 1)), np.tile([-0.3, 0.0], (50, 1))])
        f[50:] *= -1
        est = impulse_momentum_estimate(f, v, DT, 0.5)
        assert not est.known

    def test_single_sample(self):
        f, v, a = np.array([[5.0, 0.0, 0.0]]), np.array([[0.3, 0.0]]), np.array([[0.0, 0.0]])
        paper, batch, impulse = (estimate(m, f, v, a, 0.5) for m in ("paper", "batch", "impulse"))
        assert paper.mass_kg == pytest.approx(5.0 / (0.5 * G)) and paper.std_kg is None
        assert batch.mass_kg == pytest.approx(5.0 / (0.5 * G))
        assert not impulse.known


class TestValidation:
    def setup_method(self):
        rng = np.random.default_rng(0)
        _, self.f, self.v, self.a = sliding_push(5.0, 0.5, rng, n=50)

    @pytest.mark.parametrize("arg", ["f", "v", "a"])
    def test_nan_rejected_naming_argument(self, arg):
        data = {"f": self.f.copy(), "v": self.v.copy(), "a": self.a.copy()}
        data[arg][3, 1] = np.nan
        with pytest.raises(ValueError, match=rf"^{arg} "):
            paper_estimate(data["f"], data["v"], data["a"], 0.5)
        with pytest.raises(ValueError, match=rf"^{arg} "):
            batch_estimate(data["f"], data["v"], data["a"], 0.5)
        if arg != "a":
            with pytest.raises(ValueError, match=rf"^{arg} "):
                impulse_momentum_estimate(data["f"], data["v"], DT, 0.5)
            with pytest.raises(ValueError, match=rf"^{arg} "):
                static_lower_bound(data["f"], data["v"], 0.5)

    def test_nan_scalars_rejected(self):
        with pytest.raises(ValueError, match="mu"):
            batch_estimate(self.f, self.v, self.a, float("nan"))
        with pytest.raises(ValueError, match="dt"):
            impulse_momentum_estimate(self.f, self.v, float("nan"), 0.5)
        with pytest.raises(ValueError, match="g"):
            paper_estimate(self.f, self.v, self.a, 0.5, g=0.0)

    def test_shapes(self):
        with pytest.raises(ValueError, match="f must have shape"):
            batch_estimate(self.f[:, :2], self.v, self.a, 0.5)
        with pytest.raises(ValueError, match="v must have shape"):
            batch_estimate(self.f, self.v[:-1], self.a, 0.5)
        with pytest.raises(ValueError, match="a must have shape"):
            batch_estimate(self.f, self.v, self.a[:, :1], 0.5)
        with pytest.raises(ValueError, match="dt must be"):
            impulse_momentum_estimate(self.f, self.v, np.full(3, DT), 0.5)

    def test_three_component_velocity_uses_xy(self):
        v3 = np.column_stack([self.v, np.full(len(self.v), 7.0)])
        a3 = np.column_stack([self.a, np.full(len(self.a), -3.0)])
        assert batch_estimate(self.f, v3, a3, 0.5).mass_kg == pytest.approx(5.0)

    def test_parameters(self):
        with pytest.raises(ValueError, match="peak_quantile"):
            paper_estimate(self.f, self.v, self.a, 0.5, peak_quantile=1.5)
        with pytest.raises(ValueError, match="n_est"):
            paper_estimate(self.f, self.v, self.a, 0.5, n_est=0)
        with pytest.raises(ValueError, match="mu"):
            batch_estimate(self.f, self.v, self.a, -0.1)

    def test_mass_estimate_rejects_nan(self):
        with pytest.raises(ValueError, match="mass_kg"):
            MassEstimate(float("nan"), None, 0, None, "batch")


class TestSmooth:
    def test_lines_pass_exactly_and_short_windows_unchanged(self):
        t = np.arange(2000) * DT
        line = np.column_stack([3.0 * t + 1.0, -2.0 * t])
        assert np.allclose(smooth(line, DT, 5.0), line, atol=1e-12)
        short = np.random.default_rng(0).normal(size=(9, 2))
        assert np.array_equal(smooth(short, DT, 5.0), short)

    def test_attenuates_noise_keeps_slow_signal(self):
        rng = np.random.default_rng(1)
        t = np.arange(4000) * DT
        slow = np.sin(2 * np.pi * 1.0 * t)
        out = smooth(slow + rng.normal(0.0, 10.0, t.size), DT, 5.0)
        inner = slice(400, -400)
        assert np.std(out[inner] - slow[inner]) < 1.0
        # |H|² of the zero-phase 2nd-order Butterworth at f = f_c is 1/4.
        at_cutoff = np.sin(2 * np.pi * 5.0 * t)
        gain = np.std(smooth(at_cutoff, DT, 5.0)[inner]) / np.std(at_cutoff[inner])
        assert gain == pytest.approx(0.5, rel=0.02)

    def test_validation(self):
        with pytest.raises(ValueError, match="cutoff_hz"):
            smooth(np.zeros(100), DT, 1000.0)
        with pytest.raises(ValueError, match="x contains"):
            smooth(np.full(100, np.nan), DT, 5.0)


class TestWindows:
    def test_estimate_from_samples_dispatch_and_lower_bound(self):
        rng = np.random.default_rng(11)
        m, mu = 11.0, 0.45
        t, f, v, a = sliding_push(m, mu, rng, n=1000, t0=0.1)
        # 0.1 s of static push before break-away at 60 % of the friction limit.
        t_s = np.arange(200) * DT
        f_s = np.tile([0.6 * mu * m * G, 0.0, 0.0], (200, 1))
        # The velocity jumps at break-away in this synthetic window, so a is given: its
        # numerical derivative would be an unmodelled 300 m/s² spike.
        still = np.zeros((200, 2))
        window = ContactWindow(
            np.r_[t_s, t], np.vstack([f_s, f]), np.vstack([still, v]), np.vstack([still, a])
        )
        for method in ESTIMATORS:
            est = estimate_from_samples(window, mu, method)
            assert est.method == method
            assert est.mass_kg == pytest.approx(m, rel=0.01)
            assert est.lower_bound_kg == pytest.approx(0.6 * m)
        with pytest.raises(ValueError, match="method"):
            estimate_from_samples(window, mu, "median")

    def test_unmoved_box_is_unknown_with_a_bound(self):
        window = ContactWindow(
            np.arange(100) * DT, np.tile([20.0, 0.0, 0.0], (100, 1)), np.zeros((100, 2))
        )
        est = estimate_from_samples(window, 0.5)
        assert not est.known
        assert est.lower_bound_kg == pytest.approx(20.0 / (0.5 * G))

    def test_empty_window(self):
        window = ContactWindow(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 2)))
        for method in ESTIMATORS:
            assert not estimate_from_samples(window, 0.5, method).known

    def test_subsample_counts_clip_to_available(self):
        rng = np.random.default_rng(12)
        m, mu = 4.0, 0.3
        t, f, v, a = sliding_push(m, mu, rng, n=1500)
        window = ContactWindow(t, f, v, a)
        results = subsample_counts(window, mu)
        assert [(r.requested, r.used) for r in results] == [
            (1000, 1000),
            (2000, 1500),
            (3000, 1500),
        ]
        assert [r.estimate.n_samples for r in results] == [1000, 1500, 1500]
        for r in results:
            assert r.estimate.mass_kg == pytest.approx(m, rel=0.01)
        paper = subsample_counts(window, mu, counts=(10,), method="paper")
        assert paper[0].estimate.method == "paper" and paper[0].used == 10

    def test_window_validation(self):
        with pytest.raises(ValueError, match="t must be strictly increasing"):
            ContactWindow(np.array([0.0, 0.0]), np.zeros((2, 3)), np.zeros((2, 2)))
        with pytest.raises(ValueError, match="v must have shape"):
            ContactWindow(np.array([0.0, 1.0]), np.zeros((2, 3)), np.zeros((3, 2)))


def test_impulse_balance_against_the_motion_is_unknown_not_zero():
    # The force resists the sliding box's motion (it pulls against it): no mass explains it.
    rng = np.random.default_rng(7)
    _, f, v, _ = sliding_push(8.0, 0.5, rng, n=400)
    est = impulse_momentum_estimate(-f, v, DT, 0.5)
    assert not est.known and est.mass_kg is None
