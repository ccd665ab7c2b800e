"""The gait clock's standing pieces: the support test, the load share, the settling cubic."""

import math

import numpy as np
import pytest

from safewalk.biped import LEFT, RIGHT
from safewalk.config import ControllerConfig
from safewalk.gait.hlip import HlipModel
from safewalk.gait.scheduler import (
    STAND_SETTLE_S,
    GaitScheduler,
    capture_point,
    left_share,
    support_excess,
)
from safewalk.geometry import HeadingFrame

FEET = np.array([[0.0, 0.15], [0.0, -0.15]])  # left, right pivots [m]


def test_the_capture_point_is_where_the_lip_comes_to_rest_over_its_pivot():
    # x(t) = x0 cosh λt + v0/λ sinh λt about a pivot at ξ: it tends to ξ only if x0 + v0/λ = ξ.
    lam = 3.2
    xi = capture_point(np.array([0.1, -0.2, 0.9]), np.array([0.64, 0.32, 0.5]), lam)
    np.testing.assert_allclose(xi, [0.1 + 0.2, -0.2 + 0.1])
    t = np.linspace(0.0, 3.0, 7)
    x = (0.1 - xi[0]) * np.cosh(lam * t) + 0.64 / lam * np.sinh(lam * t)
    np.testing.assert_allclose(x, (0.1 - xi[0]) * np.exp(-lam * t), atol=1e-12)


def test_support_is_the_band_between_the_feet_and_along_their_soles():
    frame = HeadingFrame.from_yaw(0.0)
    assert support_excess(frame, np.array([0.0, 0.0]), FEET, 0.1) == pytest.approx(-0.1)
    assert support_excess(frame, np.array([0.0, 0.2]), FEET, 0.1) == pytest.approx(0.05)
    assert support_excess(frame, np.array([-0.15, 0.0]), FEET, 0.1) == pytest.approx(0.05)
    # The same feet and point turned by 90°: the same answer.
    turned = HeadingFrame.from_yaw(math.pi / 2)
    rotate = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert support_excess(turned, rotate @ [0.0, 0.2], FEET @ rotate.T, 0.1) == pytest.approx(0.05)


def test_load_share_puts_the_centre_of_pressure_beyond_the_capture_point_error():
    middle = np.zeros(2)
    assert left_share(middle, middle, FEET, gain=1.0) == pytest.approx(0.5)
    # ξ 3 cm left of a still reference: p* = ξ + (ξ − ξ_ref) = 6 cm left, α = 0.5 + 0.06 / 0.3.
    assert left_share(np.array([0.0, 0.03]), middle, FEET, gain=1.0) == pytest.approx(0.7)
    assert left_share(np.array([0.0, -0.03]), middle, FEET, gain=1.0) == pytest.approx(0.3)
    # Neither foot is ever unloaded: clipped at the limits.
    assert left_share(np.array([0.0, 0.5]), middle, FEET, gain=1.0) == 0.9
    assert left_share(np.array([0.0, -0.5]), middle, FEET, gain=1.0, limits=(0.2, 0.8)) == 0.2
    # Sagittal error alone moves no load between side-by-side feet.
    assert left_share(np.array([0.05, 0.0]), middle, FEET, gain=1.0) == pytest.approx(0.5)


def scheduler():
    cfg = ControllerConfig()
    model = HlipModel(cfg.hlip.z0, cfg.hlip.t_ssp, cfg.hlip.t_dsp)
    return GaitScheduler(model, cfg.hlip.step_width, cfg.hlip.z0, cfg.swing, 0.0, 0.05)


def test_standing_settles_from_the_com_state_to_rest_over_the_middle_of_the_feet():
    gait = scheduler()
    com, velocity = np.array([0.1, 0.02, 0.85]), np.array([0.0, 0.3, 0.0])
    gait.begin_stand(2.0, com, velocity, FEET)
    assert gait.state.mode == "stand"
    start = gait.stand_reference(2.0)
    np.testing.assert_allclose(start.com, com, atol=1e-12)
    np.testing.assert_allclose(start.com_velocity, velocity, atol=1e-12)
    assert not start.done
    # The velocity is the position's derivative.
    t, dt = 2.3, 1e-6
    rate = (gait.stand_reference(t + dt).com - gait.stand_reference(t - dt).com) / (2 * dt)
    np.testing.assert_allclose(gait.stand_reference(t).com_velocity, rate, atol=1e-6)
    end = gait.stand_reference(2.0 + STAND_SETTLE_S + 1e-9)
    np.testing.assert_allclose(end.com, [0.0, 0.0, gait.z0], atol=1e-12)
    np.testing.assert_allclose(end.com_velocity, 0.0, atol=1e-12)
    assert end.done and gait.stand_reference(10.0).done


@pytest.mark.parametrize(("swing", "half"), [(LEFT, True), (RIGHT, False)])
def test_a_standing_robot_steps_out_with_the_leg_it_is_told(swing, half):
    gait = scheduler()
    gait.begin_stand(2.0, np.zeros(3), np.zeros(3), FEET)
    gait.step_out(swing, half)
    state = gait.state
    assert state.mode == "walk" and state.swing == swing
    assert state.step_time == (0.5 * gait.model.t_ssp if half else 0.0)
