"""The behaviour stage: when the robot may stand still, and which way it faces."""

import numpy as np
import pytest

from safewalk.behaviour.command import Behaviour
from safewalk.config import NavigationConfig, ProbeConfig
from safewalk.geometry import HeadingFrame


def behaviour(goal=(1.5, 0.0), yaw=0.0, goal_yaw=None, **navigation):
    stage = Behaviour(np.array(goal), HeadingFrame.from_yaw(yaw), NavigationConfig(**navigation),
                      None, ProbeConfig(), None, 1, 0, goal_yaw=goal_yaw)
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


def test_a_goal_behind_is_turned_to_in_place_before_walking():
    stage = behaviour((-3.0, 0.0))
    command = stage.command(0.5, np.zeros(2), 0, lambda: None)
    assert command.heading == pytest.approx(np.pi)
    np.testing.assert_allclose(command.velocity, 0.0, atol=1e-12)  # it holds the start
    # Once the heading faces the path the reference starts from there, and it walks forward.
    stage.frame = HeadingFrame.from_yaw(command.heading)
    stage.command(4.0, np.zeros(2), 12, lambda: None)
    assert stage.navigator.start_time == 4.0
    command = stage.command(6.0, np.zeros(2), 18, lambda: None)
    assert command.velocity[0] > 0.1 and abs(command.velocity[1]) < 1e-9


def test_a_goal_ahead_within_the_turn_limit_walks_at_once():
    stage = behaviour((3.0, 1.0))
    stage.command(0.5, np.zeros(2), 0, lambda: None)  # the rate limit starts from rest
    command = stage.command(1.0, np.zeros(2), 0, lambda: None)
    assert command.heading == pytest.approx(np.arctan2(1.0, 3.0))
    assert command.velocity[0] > 0.0 and stage.navigator.start_time == 0.0


def test_near_the_goal_the_heading_turns_to_goal_yaw_and_only_then_is_it_at_rest():
    stage = behaviour((1.5, 0.0), goal_yaw=-1.0)
    assert stage.heading_target(np.zeros(2)) == 0.0  # the path's on the way
    at_goal = np.array([1.5, 0.0])
    assert stage.heading_target(at_goal) == -1.0
    end = stage.navigator.duration
    assert not stage.at_rest(end, at_goal)  # not facing goal_yaw yet
    stage.frame = HeadingFrame.from_yaw(-1.0)
    assert stage.at_rest(end, at_goal)


def test_without_turning_the_command_keeps_the_heading():
    stage = behaviour((-3.0, 0.0), turn=False)
    stage.command(0.5, np.zeros(2), 0, lambda: None)
    command = stage.command(1.0, np.zeros(2), 0, lambda: None)
    assert command.heading is None and command.velocity[0] < 0.0  # walks backward
