"""Heading frames, angle wrap and quaternions against closed forms and MuJoCo's own routines."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from safewalk.geometry import (
    HeadingFrame,
    quat_mul,
    quat_yaw,
    vector_norm,
    wrap_angle,
    yaw_quat,
)

angles = st.floats(-10.0, 10.0, allow_nan=False)
coords = st.floats(-100.0, 100.0, allow_nan=False)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


quats = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(unit)


@given(angles, coords, coords)
def test_heading_frame_round_trips_and_turns_the_heading_onto_x(yaw, x, y):
    frame = HeadingFrame.from_yaw(yaw)
    back = frame.to_world(frame.to_local((x, y)))
    np.testing.assert_allclose(back, (x, y), atol=1e-9)
    np.testing.assert_allclose(frame.to_local((math.cos(yaw), math.sin(yaw))), (1.0, 0.0),
                               atol=1e-12)


def test_speed_box_clips_in_the_heading_frame():
    frame = HeadingFrame.from_yaw(math.pi / 2)  # facing +y
    assert frame.clip_local(0.0, 2.0, 0.2, 0.5, 0.1) == pytest.approx((0.5, 0.0), abs=1e-12)
    assert frame.clip_local(0.0, -2.0, 0.2, 0.5, 0.1) == pytest.approx((-0.2, 0.0), abs=1e-12)
    assert frame.clip_local(3.0, 0.0, 0.2, 0.5, 0.1) == pytest.approx((0.0, -0.1), abs=1e-12)


@given(angles)
def test_wrap_angle_lands_in_the_half_open_circle(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


@given(angles)
def test_yaw_quat_and_quat_yaw_are_inverse(yaw):
    assert math.isclose(math.cos(quat_yaw(yaw_quat(yaw)) - yaw), 1.0, abs_tol=1e-12)


@given(quats, quats)
def test_quat_mul_is_mujocos_product(a, b):
    expected = np.zeros(4)
    mujoco.mju_mulQuat(expected, a, b)
    np.testing.assert_allclose(quat_mul(a, b), expected, atol=1e-15)


def test_vector_norm_is_numpys_to_the_bit():
    rng = np.random.default_rng(3)
    for n in (2, 3, 5):
        for _ in range(500):
            v = rng.normal(0.0, 10.0 ** rng.uniform(-6, 3), n)
            assert vector_norm(v) == float(np.linalg.norm(v))
