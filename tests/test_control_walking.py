"""The walking controller's standing at rest and turning: closed-loop MuJoCo runs on flat ground."""

import numpy as np
import pytest

from safewalk.runner import Episode
from safewalk.scenario import load_scenario

STAND = "controller.navigation.stand=true"
SHORT = ["goal=[1.0,0.0]", "duration_s=10.0"]  # at rest from about 6 s


def run(overrides):
    """Run flat with ``overrides``; the summary and (time, gait mode) of every control tick."""
    episode = Episode(load_scenario("flat", overrides), "baseline")
    modes = []
    episode.on_step = lambda data: modes.append((float(data.time),
                                                  episode.controller.gait.state.mode))
    return episode, episode.run(), modes


@pytest.fixture(scope="module")
def standing():
    return run([*SHORT, STAND])


def test_at_the_goal_the_robot_stops_stepping_and_stands(standing):
    episode, summary, modes = standing
    assert summary["status"] == "reached"
    first = next(t for t, mode in modes if mode == "stand")
    assert all(mode == "stand" for t, mode in modes if t >= first)
    assert summary["standing_time_s"] == pytest.approx(10.0 - first, abs=0.01)
    assert summary["standing_time_s"] > 2.5
    # No footstep after the gait stopped.
    assert all(t <= first for t, *_ in episode.metrics.footsteps)


def test_a_push_while_standing_is_met_by_stepping_and_standing_again():
    push = "pushes=[{start_s=8.0, duration_s=0.2, force_n=[0.0,60.0,0.0]}]"
    episode, summary, modes = run(["goal=[1.0,0.0]", "duration_s=12.0", push, STAND])
    assert summary["status"] == "reached", summary["status_detail"]
    changes = [mode for (_, mode), (_, before) in zip(modes[1:], modes, strict=False)
               if mode != before]
    assert changes[-3:] == ["stand", "walk", "stand"]
    stepped = [t for t, *_ in episode.metrics.footsteps if t > 8.0]
    assert 2 <= len(stepped) <= 12


def test_by_default_the_robot_steps_in_place():
    episode, summary, modes = run(SHORT)
    assert summary["status"] == "reached" and summary["standing_time_s"] == 0.0
    assert {mode for _, mode in modes} == {"shift", "walk"}
    assert any(t > 9.0 for t, *_ in episode.metrics.footsteps)



def test_a_half_turn_in_place_ends_facing_goal_yaw():
    episode = Episode(load_scenario("step_in_place", ["duration_s=9.0", "goal_yaw=3.14159"]),
                      "baseline")
    summary = episode.run()
    assert summary["status"] == "reached", summary["status_detail"]
    assert abs(summary["heading_error_final_rad"]) < 0.1
    assert summary["goal_error_m"] < 0.15  # turned on the spot
    # At most turn_step_max per step: the 180° took at least ceil(π / 0.25) = 13 steps.
    assert summary["n_steps"] >= 13


def test_a_goal_behind_is_reached_facing_the_way_it_was_walked():
    episode = Episode(load_scenario("flat", ["goal=[-2.0,0.0]", "duration_s=20.0"]), "baseline")
    summary = episode.run()
    assert summary["status"] == "reached", summary["status_detail"]
    assert abs(summary["heading_error_final_rad"]) < 0.15
    assert abs(abs(summary["final_yaw_rad"]) - 3.14159) < 0.15
    # It turned first, then walked forward: once it faced the goal the command never pointed
    # backward (while turning in place it holds the start, a few cm/s either way).
    facing = np.abs(np.abs(np.asarray(episode.log["yaw"])) - np.pi) < 0.15
    sagittal = np.asarray(episode.log["desired_velocity"])[np.argmax(facing):, 0]
    assert sagittal.min() > -0.02 and sagittal.max() > 0.2
    assert summary["yaw_error_max_rad"] < 0.3
