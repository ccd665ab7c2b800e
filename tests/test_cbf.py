"""Disk barrier and its exponential-CBF condition on the double integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.safety.cbf import (
    DiskBarrier,
    SegmentBarrier,
    barrier_constraint,
    footprint_radius,
    margin_for_extent,
    segment_constraint,
)

coord = st.floats(-3.0, 3.0)
speed = st.floats(-2.0, 2.0)
gain = st.floats(0.2, 10.0)


def test_sign_outside_is_safe_and_zero_on_inflated_circle():
    barrier = DiskBarrier((1.0, -2.0), radius=0.5, margin=0.11)
    assert barrier.value((1.0, -2.0)) == pytest.approx(-(0.25 + 0.11))
    assert barrier.value((4.0, -2.0)) == pytest.approx(9.0 - 0.36)
    assert math.sqrt(barrier.radius**2 + barrier.margin) == pytest.approx(0.6)
    assert barrier.value((1.0 + 0.6, -2.0)) == pytest.approx(0.0, abs=1e-12)


def test_barrier_is_hashable_and_compares_by_value():
    assert DiskBarrier((1, 2), 0.5, 0.1) == DiskBarrier((1.0, 2.0), 0.5, 0.1)
    assert len({DiskBarrier((1, 2), 0.5), DiskBarrier((1.0, 2.0), 0.5)}) == 1


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"center": (0.0, 0.0), "radius": -0.1}, "radius"),
        ({"center": (0.0, 0.0), "radius": 0.5, "margin": -0.01}, "margin"),
        ({"center": (0.0, math.nan), "radius": 0.5}, "center"),
        ({"center": (0.0, 0.0, 0.0), "radius": 0.5}, "center"),
    ],
)
def test_barrier_rejects_bad_geometry(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DiskBarrier(**kwargs)


@pytest.mark.parametrize(("k1", "k2", "name"), [(0.0, 1.0, "k1"), (1.0, -2.0, "k2")])
def test_constraint_rejects_non_positive_gains(k1, k2, name):
    with pytest.raises(ValueError, match=name):
        barrier_constraint(np.zeros(4), DiskBarrier((1.0, 0.0), 0.5), k1, k2)


def _relative_h(t, x, u, center, center_velocity, threshold):
    """h along the exact double-integrator motion under constant u and a constant-velocity B."""
    phi = x[:2] + t * x[2:] + 0.5 * t * t * u
    b = center + t * center_velocity
    return float(np.sum((phi - b) ** 2)) - threshold


@settings(max_examples=150, deadline=None)
@given(
    x=st.tuples(coord, coord, speed, speed),
    u=st.tuples(speed, speed),
    c=st.tuples(coord, coord),
    vb=st.tuples(speed, speed),
    k1=gain,
    k2=gain,
    moving=st.booleans(),
)
def test_condition_is_hddot_plus_gains_times_derivatives(x, u, c, vb, k1, k2, moving):
    """aᵀu − b = ḧ + (k₁+k₂)ḣ + k₁k₂h, with ḣ, ḧ from finite differences of the true motion."""
    x, u, c = np.array(x), np.array(u), np.array(c)
    vb = np.array(vb) if moving else np.zeros(2)
    barrier = DiskBarrier(tuple(c), radius=0.4, margin=0.05)
    a, b, h = barrier_constraint(x, barrier, k1, k2, vb if moving else None)
    # h is a quartic in t (constant relative acceleration), so the five-point stencils below
    # are exact up to round-off; dt = 1e-2 keeps that round-off small.
    dt = 1e-2
    hm2, hm, h0, hp, hp2 = (_relative_h(k * dt, x, u, c, vb, 0.21) for k in (-2, -1, 0, 1, 2))
    h_dot = (hm2 - 8 * hm + 8 * hp - hp2) / (12 * dt)
    h_ddot = (-hm2 + 16 * hm - 30 * h0 + 16 * hp - hp2) / (12 * dt**2)
    assert h == pytest.approx(h0, abs=1e-12)
    expected = h_ddot + (k1 + k2) * h_dot + k1 * k2 * h0
    assert float(a @ u) - b == pytest.approx(expected, abs=1e-6)


def test_approaching_obstacle_tightens_the_condition():
    x = np.array([0.0, 0.0, 0.0, 0.0])
    barrier = DiskBarrier((1.0, 0.0), 0.5)
    a_static, b_static, _ = barrier_constraint(x, barrier, 2.0, 2.0)
    a_moving, b_moving, _ = barrier_constraint(x, barrier, 2.0, 2.0, (-0.5, 0.0))
    np.testing.assert_allclose(a_moving, a_static)
    # Closing at 0.5 m/s: ḣ < 0 raises b, i.e. demands more acceleration away from B.
    assert b_moving > b_static + 1.0


def test_footprint_radius_is_half_diagonal():
    assert footprint_radius((2.0, 1.0)) == pytest.approx(0.5 * math.sqrt(5.0))
    assert footprint_radius(np.array([0.6, 0.8])) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="size_xy"):
        footprint_radius((-1.0, 1.0))
    with pytest.raises(ValueError, match="size_xy"):
        footprint_radius((1.0, 1.0, 1.0))


@given(r=st.floats(0.0, 2.0), d=st.floats(0.0, 1.0))
def test_margin_puts_zero_level_at_radius_plus_extent(r, d):
    barrier = DiskBarrier((0.3, -0.2), r, margin_for_extent(r, d))
    assert math.sqrt(r**2 + barrier.margin) == pytest.approx(r + d, abs=1e-12)
    assert barrier.value((0.3 + r + d, -0.2)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("r", "d", "name"), [(-1.0, 0.1, "radius"), (0.5, -0.1, "extent")])
def test_margin_rejects_negative_inputs(r, d, name):
    with pytest.raises(ValueError, match=name):
        margin_for_extent(r, d)


def _wall_h_along(barrier, x, u, t):
    """h at time t of φ(t) = φ + φ̇ t + ½ u t² (exact motion of the double integrator)."""
    phi = x[:2] + x[2:] * t + 0.5 * np.asarray(u) * t * t
    return barrier.value(phi)


@pytest.mark.parametrize("position", [[1.0, 0.7], [-0.6, 0.4], [3.4, -0.5]])
def test_segment_condition_is_the_exponential_cbf_of_the_wall(position):
    """aᵀu − b = ḧ + (k₁ + k₂)ḣ + k₁k₂h, derivatives by finite differences of the exact motion.

    Beside the wall, past its start and past its end (the disk round that end).
    """
    wall = SegmentBarrier((0.0, 0.0), (3.0, 0.0), 0.3)
    x = np.array([*position, 0.2, -0.3])
    u = np.array([0.4, -0.1])
    k1, k2 = 1.0, 2.0
    a, b, h = segment_constraint(x, wall, k1, k2)
    dt = 1e-4
    h0 = _wall_h_along(wall, x, u, 0.0)
    hp, hm = _wall_h_along(wall, x, u, dt), _wall_h_along(wall, x, u, -dt)
    h_dot = (hp - hm) / (2 * dt)
    h_ddot = (hp - 2 * h0 + hm) / dt ** 2
    assert h == pytest.approx(h0)
    assert float(a @ u) - b == pytest.approx(h_ddot + (k1 + k2) * h_dot + k1 * k2 * h0,
                                             rel=1e-5, abs=1e-6)


def test_segment_barrier_value_is_the_squared_distance_less_the_radius():
    wall = SegmentBarrier((0.0, 0.0), (2.0, 0.0), 0.5)
    assert wall.value((1.0, 1.0)) == pytest.approx(1.0 - 0.25)
    assert wall.value((3.0, 0.0)) == pytest.approx(1.0 - 0.25)
    assert wall.value((1.0, 0.2)) < 0.0
    with pytest.raises(ValueError, match="differ"):
        SegmentBarrier((1.0, 1.0), (1.0, 1.0), 0.1)
