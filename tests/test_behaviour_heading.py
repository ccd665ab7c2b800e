"""The heading reference of goal navigation and its per-step turn (closed forms)."""

import math

import numpy as np
import pytest

from safewalk.behaviour.heading import facing_error, heading_between, path_heading, turn_step


def test_the_path_heading_points_from_the_start_to_the_goal():
    assert path_heading(np.zeros(2), np.array([-3.0, 0.0]), 0.2, 0.5) == pytest.approx(math.pi)
    assert path_heading(np.array([1.0, 1.0]), np.array([1.0, 4.0]), 0.2, 0.5) == pytest.approx(
        math.pi / 2)
    assert path_heading(np.zeros(2), np.array([2.0, -2.0]), 0.0, 0.5) == pytest.approx(
        -math.pi / 4)


def test_a_short_move_keeps_the_heading():
    assert path_heading(np.zeros(2), np.array([0.0, 0.3]), 0.2, 0.5) == 0.2
    assert path_heading(np.zeros(2), np.zeros(2), -1.0, 0.5) == -1.0
    # A zero threshold faces any non-zero move.
    assert path_heading(np.zeros(2), np.array([0.0, 0.3]), 0.2, 0.0) == pytest.approx(math.pi / 2)


def test_each_step_turns_at_most_the_limit_the_short_way():
    assert turn_step(0.0, 1.0, 0.25) == pytest.approx(0.25)
    assert turn_step(0.0, -1.0, 0.25) == pytest.approx(-0.25)
    # Across ±π the short way: from 3.0 towards −3.0 is +0.28 rad, not −6.0.
    assert turn_step(3.0, -3.0, 0.25) == pytest.approx(3.25 - 2 * math.pi)
    # Within the limit it lands on the target exactly (wrapped), so the turn ends.
    assert turn_step(0.1, 0.2, 0.25) == pytest.approx(0.2, abs=1e-12)
    assert turn_step(0.2, 0.2, 0.25) == 0.2  # facing it: unchanged, bit for bit
    assert facing_error(turn_step(3.0, -3.0, 0.3), -3.0) == pytest.approx(0.0, abs=1e-12)


def test_a_half_turn_takes_the_number_of_steps_the_limit_allows():
    heading, steps = 0.0, 0
    while facing_error(heading, math.pi) > 1e-9:
        heading, steps = turn_step(heading, math.pi, 0.25), steps + 1
    assert steps == math.ceil(math.pi / 0.25)


def test_headings_between_go_the_short_way():
    assert heading_between(0.0, 1.0, 0.5) == pytest.approx(0.5)
    assert facing_error(heading_between(3.0, -3.0, 0.5), math.pi) == pytest.approx(0.0, abs=1e-9)
    # The share is clipped to [0, 1].
    assert heading_between(0.0, 1.0, 2.0) == pytest.approx(1.0)
    assert heading_between(0.0, 1.0, -1.0) == pytest.approx(0.0)


def test_facing_error_is_the_wrapped_distance():
    assert facing_error(3.1, -3.1) == pytest.approx(2 * math.pi - 6.2)
    assert facing_error(0.0, 0.0) == 0.0
