import numpy as np
import pytest

from safewalk.safety.margin import fit_margin


def test_fit_recovers_reach_and_tracking_from_synthetic_samples():
    rng = np.random.default_rng(0)
    n = 500
    r = 0.2
    reach = rng.uniform(0.1, 0.3, n)  # the body reaches this far towards the box
    lag = rng.uniform(0.0, 0.05, n)  # the planner this much farther than the pelvis
    pelvis = rng.uniform(0.4, 0.8, n)
    clearance = pelvis - r - reach
    fit = fit_margin(pelvis, pelvis + lag, r, clearance, near=10.0)
    assert fit.extent == pytest.approx(reach.max())
    assert fit.tracking_margin == pytest.approx(lag.max())
    assert fit.n_samples == n


def test_only_near_and_approaching_samples_count():
    pelvis = np.array([0.5, 0.5, 2.0])
    clearance = np.array([0.1, 0.05, 1.5])
    approaching = np.array([True, False, True])
    fit = fit_margin(pelvis, pelvis, 0.2, clearance, approaching, near=0.25)
    assert fit.n_samples == 1
    assert fit.extent == pytest.approx(0.5 - 0.2 - 0.1)


def test_no_near_sample_is_a_clear_error():
    with pytest.raises(ValueError, match="near"):
        fit_margin([2.0], [2.0], 0.2, [1.0], near=0.25)


def test_mismatched_shapes_are_rejected():
    with pytest.raises(ValueError, match="equal length"):
        fit_margin([1.0, 2.0], [1.0], 0.2, [0.1, 0.2])
