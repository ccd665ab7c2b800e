"""The behaviour stage's rest test: when the robot may stand still."""

import numpy as np

from safewalk.behaviour.command import Behaviour
from safewalk.config import NavigationConfig, ProbeConfig
from safewalk.geometry import HeadingFrame


def behaviour(goal=(1.5, 0.0)):
    stage = Behaviour(np.array(goal), HeadingFrame.from_yaw(0.0), NavigationConfig(), None,
                      ProbeConfig(), None, 1, 0)
    stage.reset(0.0, np.zeros(2))
    return stage


def test_at_rest_once_the_goal_reference_has_ended_within_the_tolerance():
    stage = behaviour()
    tolerance = NavigationConfig().goal_tolerance
    end = stage.navigator.duration  # the spline reaches the goal
    near = np.array([1.5 - 0.8 * tolerance, 0.0])
    assert not stage.at_rest(end - 0.1, near)  # the reference still moves
    assert stage.at_rest(end, near)
    far = np.array([1.5 - 1.5 * tolerance, 0.0])
    assert not stage.at_rest(end, far)
    assert stage.at_rest(end, far, slack=2.0)  # the hysteresis of a standing robot


def test_never_at_rest_before_reset():
    stage = Behaviour(np.array([0.0, 0.0]), HeadingFrame.from_yaw(0.0), NavigationConfig(),
                      None, ProbeConfig(), None, 1, 0)
    assert not stage.at_rest(100.0, np.zeros(2))
