"""Goal navigation (``safewalk.behaviour.navigation``): the spline and the point-target law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safewalk.behaviour.navigation import Navigator
from safewalk.config import NavigationConfig
from safewalk.geometry import HeadingFrame

FRAME = HeadingFrame.from_yaw(0.0)


def _settled_speed(config: NavigationConfig, error: float) -> float:
    """The command toward a target ``error`` ahead once the rate limit has caught up [m/s]."""
    navigator = Navigator(np.zeros(2), np.array([5.0, 0.0]), config)
    target = np.array([error, 0.0])
    for k in range(2000):
        velocity = navigator.velocity_toward(0.005 * k, np.zeros(2), FRAME, target)
    return float(velocity[0])


def test_spline_reference_runs_from_start_to_goal_at_the_reference_speed():
    config = NavigationConfig(ref_speed=0.5)
    navigator = Navigator(np.zeros(2), np.array([3.0, 0.0]), config)
    np.testing.assert_allclose(navigator.reference(0.0), [0.0, 0.0])
    np.testing.assert_allclose(navigator.reference(navigator.duration), [3.0, 0.0])
    mid = navigator.duration / 2
    speed = (navigator.reference(mid + 1e-4)[0] - navigator.reference(mid - 1e-4)[0]) / 2e-4
    assert speed == pytest.approx(0.5, rel=1e-3)


def test_far_from_a_target_the_braking_curve_and_the_limit_act():
    config = NavigationConfig()
    assert _settled_speed(config, 0.2) == pytest.approx(
        min(config.kp * 0.2, math.sqrt(config.accel_max * 0.2)))
    assert _settled_speed(config, 4.0) == pytest.approx(config.speed_max)
