import itertools
import math

import numpy as np
import pytest

from bezier_reference import bezier, bezier_derivative
from safewalk.gait.swing import SwingTrajectory, bezier_to_power

CUBIC = np.array([0.3, -1.0, 2.0, 0.5])


def explicit_cubic(c, s):
    r = 1 - s
    return r**3 * c[0] + 3 * s * r**2 * c[1] + 3 * s**2 * r * c[2] + s**3 * c[3]


def explicit_cubic_derivative(c, s):
    r = 1 - s
    return 3 * r**2 * (c[1] - c[0]) + 6 * s * r * (c[2] - c[1]) + 3 * s**2 * (c[3] - c[2])


def de_casteljau(c, s):
    points = [np.asarray(p, dtype=float) for p in c]
    while len(points) > 1:
        points = [(1 - s) * a + s * b for a, b in itertools.pairwise(points)]
    return points[0]


def peak_height(swing):
    """Highest point of Z(s) above ground_z [m]: the largest of Z at the ends and at the real
    roots of Z'(s) in [0, 1], Z the power form of the trajectory's z_coeffs."""
    poly = np.polynomial.Polynomial(bezier_to_power(swing.z_coeffs))
    roots = poly.deriv().roots()
    real = roots[np.abs(roots.imag) < 1e-9].real
    candidates = np.concatenate(([0.0, 1.0], real[(real >= 0.0) & (real <= 1.0)]))
    return float(np.max(poly(candidates)))


# --- Bezier: the reference evaluators, then the power basis against them -------------------


@pytest.mark.parametrize("s", [0.0, 0.2, 0.5, 0.77, 1.0])
def test_bezier_matches_explicit_cubic(s):
    assert bezier(CUBIC, s) == pytest.approx(explicit_cubic(CUBIC, s), abs=1e-14)
    expected_slope = explicit_cubic_derivative(CUBIC, s)
    assert bezier_derivative(CUBIC, s) == pytest.approx(expected_slope, abs=1e-13)


def test_bezier_vectorised_over_s_and_dimensions():
    coeffs = np.column_stack([CUBIC, 2 * CUBIC[::-1], np.ones(4)])
    s = np.linspace(0.0, 1.0, 11)
    value = bezier(coeffs, s)
    assert value.shape == (11, 3)
    np.testing.assert_allclose(value[:, 0], explicit_cubic(CUBIC, s), atol=1e-14)
    np.testing.assert_allclose(value[:, 1], explicit_cubic(2 * CUBIC[::-1], s), atol=1e-14)
    np.testing.assert_allclose(value[:, 2], 1.0, atol=1e-14)  # partition of unity
    assert bezier(coeffs, 0.4).shape == (3,)
    assert bezier_derivative(coeffs, s).shape == (11, 3)


def test_bezier_degree_8_matches_de_casteljau():
    rng = np.random.default_rng(0)
    coeffs = rng.normal(size=(9, 2))
    for s in np.linspace(0.0, 1.0, 13):
        np.testing.assert_allclose(bezier(coeffs, s), de_casteljau(coeffs, s), atol=1e-13)


@pytest.mark.parametrize("degree", [1, 4, 8, 12])
def test_bezier_derivative_matches_finite_differences(degree):
    coeffs = np.random.default_rng(degree).normal(size=degree + 1)
    s = np.linspace(0.05, 0.95, 10)
    h = 1e-6
    numeric = (bezier(coeffs, s + h) - bezier(coeffs, s - h)) / (2 * h)
    np.testing.assert_allclose(bezier_derivative(coeffs, s), numeric, rtol=1e-6, atol=1e-6)


def test_bezier_clips_parameter():
    assert bezier(CUBIC, -0.5) == pytest.approx(CUBIC[0])
    assert bezier(CUBIC, 1.5) == pytest.approx(CUBIC[-1])
    np.testing.assert_allclose(bezier(CUBIC, np.array([-1.0, 2.0])), [CUBIC[0], CUBIC[-1]])
    # The slope beyond an end is the one-sided end slope n (c_n − c_{n−1}).
    assert bezier_derivative(CUBIC, 3.0) == pytest.approx(3 * (CUBIC[3] - CUBIC[2]))


def test_constant_curve():
    assert bezier([2.5], 0.3) == pytest.approx(2.5)
    assert bezier_derivative([2.5], 0.3) == 0.0
    assert bezier_derivative(np.ones((1, 3)), np.zeros(4)).shape == (4, 3)
    assert bezier_to_power([2.5]) == (2.5,)


@pytest.mark.parametrize("coeffs", [np.ones((2, 2, 2)), np.ones((3, 2)), []])
def test_bezier_to_power_needs_the_points_of_a_scalar_curve(coeffs):
    with pytest.raises(ValueError, match=r"scalar curve, shape \(n \+ 1,\)"):
        bezier_to_power(coeffs)


def test_bezier_to_power_reproduces_curve():
    coeffs = np.array([0.0, 0.0, 1 / 3, 1.0, 1.0, 0.5, 0.0, 0.0, -0.05])
    power = np.polynomial.Polynomial(bezier_to_power(coeffs))
    s = np.linspace(0.0, 1.0, 21)
    np.testing.assert_allclose(power(s), bezier(coeffs, s), atol=1e-13)
    # [0, 0, 1, 1, 1] expands to 6s² − 8s³ + 3s⁴.
    np.testing.assert_allclose(bezier_to_power([0, 0, 1, 1, 1]), [0, 0, 6, -8, 3], atol=1e-15)


# --- swing trajectory ----------------------------------------------------------------------

START = np.array([0.1, -0.135, 0.03])
TARGET = np.array([0.35, -0.05])
ZMAX = 0.20
STRIKE = 0.01
GROUND = 0.02
DURATION = 0.35


@pytest.fixture
def swing() -> SwingTrajectory:
    return SwingTrajectory(START, ZMAX, STRIKE, GROUND)


def test_swing_start_point_and_zero_initial_velocity(swing):
    position, velocity = swing.evaluate(TARGET, 0.0, DURATION)
    np.testing.assert_allclose(position, START, atol=1e-15)
    np.testing.assert_allclose(velocity, 0.0, atol=1e-15)


def test_swing_end_point_strikes_below_ground(swing):
    position, velocity = swing.evaluate(TARGET, 1.0, DURATION)
    np.testing.assert_allclose(position, [*TARGET, GROUND - STRIKE], atol=1e-14)
    # xy lands with zero speed; z still descends at n (c_8 − c_7) / T = −8 d / T.
    np.testing.assert_allclose(velocity, [0.0, 0.0, -8 * STRIKE / DURATION], atol=1e-13)
    clipped, _ = swing.evaluate(TARGET, 1.3, DURATION)
    np.testing.assert_allclose(clipped, position)


def test_swing_matches_generic_bezier_formula(swing):
    z_ctrl = [0.0, 0.0, ZMAX / 3, ZMAX, ZMAX, ZMAX / 2, 0.0, 0.0, -STRIKE]
    blend_ctrl = [0.0, 0.0, 1.0, 1.0, 1.0]
    for s in np.linspace(0.0, 1.0, 9):
        b = bezier(blend_ctrl, s)
        db = bezier_derivative(blend_ctrl, s)
        expected_p = [
            *(START[:2] + (TARGET - START[:2]) * b),
            GROUND + bezier(z_ctrl, s) + (START[2] - GROUND) * (1 - b),
        ]
        expected_v = (
            np.array(
                [
                    *((TARGET - START[:2]) * db),
                    bezier_derivative(z_ctrl, s) - (START[2] - GROUND) * db,
                ]
            )
            / DURATION
        )
        position, velocity = swing.evaluate(TARGET, s, DURATION)
        np.testing.assert_allclose(position, expected_p, atol=1e-13)
        np.testing.assert_allclose(velocity, expected_v, atol=1e-12)


def test_swing_velocity_matches_time_finite_differences(swing):
    h = 1e-7
    for t in np.linspace(0.02, DURATION - 0.02, 8):
        p_plus, _ = swing.evaluate(TARGET, (t + h) / DURATION, DURATION)
        p_minus, _ = swing.evaluate(TARGET, (t - h) / DURATION, DURATION)
        _, velocity = swing.evaluate(TARGET, t / DURATION, DURATION)
        np.testing.assert_allclose(velocity, (p_plus - p_minus) / (2 * h), rtol=1e-5, atol=1e-6)


def test_swing_apex_height():
    on_floor = SwingTrajectory(np.array([0.0, 0.0, 0.0]), ZMAX, 0.0, 0.0)
    # At s = 1/2 the degree-8 Bernstein weights are C(8, i)/256:
    # (28/3 + 56 + 70 + 56/2) / 256 = 163⅓ / 256 of zmax.
    z_half = on_floor.evaluate(np.zeros(2), 0.5, 1.0)[0][2]
    assert z_half == pytest.approx(ZMAX * (28 / 3 + 56 + 70 + 28) / 256, rel=1e-12)
    s = np.linspace(0.0, 1.0, 20001)
    z = np.array([on_floor.evaluate(np.zeros(2), si, 1.0)[0][2] for si in s[::10]])
    assert peak_height(on_floor) == pytest.approx(z.max(), abs=1e-7)
    # The control-point height zmax is not reached: the peak is ≈ 0.658 zmax near s ≈ 0.45.
    assert peak_height(on_floor) == pytest.approx(0.658 * ZMAX, rel=1e-3)
    assert 0.4 < s[::10][z.argmax()] < 0.5
    assert peak_height(on_floor) < ZMAX


def test_swing_peak_scales_with_apex_height():
    low = SwingTrajectory(START, 0.1, 0.0, GROUND)
    high = SwingTrajectory(START, 0.3, 0.0, GROUND)
    assert peak_height(high) == pytest.approx(3 * peak_height(low), rel=1e-12)


def test_swing_start_is_copied_read_only():
    start = START.copy()
    swing = SwingTrajectory(start, ZMAX, STRIKE, GROUND)
    start[0] = 99.0
    assert swing.start[0] == pytest.approx(START[0])
    with pytest.raises(ValueError):
        swing.start[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"start": np.zeros(2)}, "start"),
        ({"start": np.array([0.0, math.nan, 0.0])}, "start"),
        ({"apex_height": -0.1}, "apex_height"),
        ({"strike_depth": -0.01}, "strike_depth"),
        ({"ground_z": math.inf}, "ground_z"),
    ],
)
def test_swing_validation_names_the_field(kwargs, name):
    args = {"start": START, "apex_height": ZMAX, "strike_depth": STRIKE, "ground_z": GROUND}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        SwingTrajectory(**args)


def test_swing_rejects_non_positive_duration(swing):
    with pytest.raises(ValueError, match="duration"):
        swing.evaluate(TARGET, 0.5, 0.0)
