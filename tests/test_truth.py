"""The contact metrics on a small hand-written world (no Cassie): signs, sums, friction, gaps;
the clearance of capsules to disks on hand-placed segments."""

import mujoco
import numpy as np
import pytest

from safewalk.world.truth import (
    ContactForceReader,
    box_geoms,
    contact_forces_on,
    disk_clearance,
    disk_clearances_nb,
)
from truth_checks import (
    box_floor_friction_coefficients,
    contact_friction_coefficients,
    floor_box_forces,
)

G = 9.81
# Two stacked boxes (lower 1 kg, upper 2 kg) and a box with its own floor μ through a pair.
XML = """
<mujoco>
  <option timestep="0.001" cone="elliptic" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" friction="1 0.005 0.0001"/>
    <body name="lower" pos="0 0 0.1">
      <freejoint/>
      <geom name="lower" type="box" size="0.1 0.1 0.1" mass="1" friction="0.4 0.005 0.0001"/>
    </body>
    <body name="upper" pos="0 0 0.25">
      <freejoint/>
      <geom name="upper" type="box" size="0.05 0.05 0.05" mass="2"/>
    </body>
    <body name="paired" pos="1 0 0.1">
      <freejoint/>
      <geom name="paired" type="box" size="0.1 0.1 0.1" mass="3"/>
    </body>
    <body name="two-geoms" pos="2 0 1">
      <geom type="sphere" size="0.05" contype="0" conaffinity="0"/>
      <geom type="sphere" size="0.05" pos="0.2 0 0" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <contact>
    <pair geom1="floor" geom2="paired" friction="0.25 0.25 0.005 0.0001 0.0001"
          solref="0.02 1"/>
  </contact>
</mujoco>
"""


@pytest.fixture(scope="module")
def world():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    ids = {name: model.geom(name).id for name in ("floor", "lower", "upper", "paired")}
    return model, data, ids


def test_stack_forces_have_newtons_signs(world):
    model, data, ids = world
    # Upper rests on lower: lower pushes upper up by 2 g, upper pushes lower down by 2 g.
    # Both directions are asked, so one of them reads the contact with the target as geom1.
    np.testing.assert_allclose(
        contact_forces_on(model, data, [ids["lower"]], [ids["upper"]]), [[0, 0, 2 * G]],
        atol=1e-3)
    np.testing.assert_allclose(
        contact_forces_on(model, data, [ids["upper"]], [ids["lower"]]), [[0, 0, -2 * G]],
        atol=1e-3)
    # The floor carries the whole stack through the lower box.
    np.testing.assert_allclose(
        floor_box_forces(model, data, [ids["lower"], ids["upper"], ids["paired"]]),
        [[0, 0, 3 * G], [0, 0, 0], [0, 0, 3 * G]], atol=1e-3)


def test_sources_are_summed_and_targets_kept_apart(world):
    model, data, ids = world
    both = contact_forces_on(model, data, [ids["floor"], ids["upper"]], [ids["lower"]])
    np.testing.assert_allclose(both, [[0, 0, G]], atol=1e-3)  # 3 g up − 2 g down = its weight
    np.testing.assert_allclose(
        contact_forces_on(model, data, [ids["floor"]], [ids["upper"], ids["lower"]]),
        [[0, 0, 0], [0, 0, 3 * G]], atol=1e-3)
    assert contact_forces_on(model, data, [ids["floor"]], []).shape == (0, 3)


def test_friction_is_the_geom_maximum_or_the_pairs(world):
    model, data, ids = world
    # The lower box's 0.4 loses to the floor's 1 (MuJoCo takes the maximum) ...
    lower = box_floor_friction_coefficients(model, data, ids["lower"])
    assert lower.size == 4 and np.all(lower == 1.0)
    # ... while the explicit pair sets 0.25 whatever the geoms say.
    paired = box_floor_friction_coefficients(model, data, ids["paired"])
    assert paired.size == 4 and np.all(paired == 0.25)
    # Argument order does not matter.
    np.testing.assert_array_equal(
        contact_friction_coefficients(model, data, [ids["floor"]], [ids["paired"]]), paired)
    assert contact_friction_coefficients(model, data, [ids["upper"]], [ids["paired"]]).size == 0


def test_box_geoms(world):
    model, _, ids = world
    bodies = [model.body(name).id for name in ("paired", "lower")]
    np.testing.assert_array_equal(box_geoms(model, bodies), [ids["paired"], ids["lower"]])
    with pytest.raises(ValueError, match="two-geoms"):
        box_geoms(model, [model.body("two-geoms").id])


def test_a_reader_built_once_follows_the_state(world):
    model, data, ids = world
    reader = ContactForceReader(model, [ids["floor"]], [ids["lower"], ids["paired"]])
    np.testing.assert_array_equal(
        reader(data),
        contact_forces_on(model, data, [ids["floor"]], [ids["lower"], ids["paired"]]))
    # Every box 1 m up: the stack still touches itself, but no contact joins the floor.
    lifted = mujoco.MjData(model)
    for joint in range(model.njnt):
        lifted.qpos[model.jnt_qposadr[joint] + 2] += 1.0
    mujoco.mj_forward(model, lifted)
    assert lifted.ncon > 0 and np.array_equal(reader(lifted), np.zeros((2, 3)))
    np.testing.assert_allclose(reader(data), [[0, 0, 3 * G], [0, 0, 3 * G]], atol=1e-3)


def capsules(*segments):
    """geom_xpos, geom_xmat, geom_size of capsules given as (a, b, radius) end points [m]."""
    xpos, xmat, size = [], [], []
    for a, b, rho in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        axis = (b - a) / np.linalg.norm(b - a)
        # Any rotation whose third column is the capsule axis.
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, axis)
        x /= np.linalg.norm(x)
        xmat.append(np.column_stack((x, np.cross(axis, x), axis)).reshape(-1))
        xpos.append((a + b) / 2)
        size.append((rho, np.linalg.norm(b - a) / 2, 0.0))
    return np.array(xpos), np.array(xmat), np.array(size)


def brute_clearance(segments, centre, radius, height, samples=20001):
    """The gap by sampling each segment densely (the part with z ≤ height + ρ)."""
    best = np.inf
    for a, b, rho in segments:
        s = np.linspace(0.0, 1.0, samples)[:, None]
        points = np.asarray(a) + s * (np.asarray(b) - np.asarray(a))
        low = points[points[:, 2] <= height + rho]
        if len(low):
            best = min(best, np.hypot(*(low[:, :2] - centre).T).min() - rho - radius)
    return best


def test_clearance_of_a_vertical_capsule_is_its_horizontal_gap():
    segments = [((1.0, 0.0, 0.3), (1.0, 0.0, 0.7), 0.05)]
    xpos, xmat, size = capsules(*segments)
    gaps = disk_clearances_nb(xpos, xmat, size, np.array([0]), np.zeros((2, 2)),
                              np.array([0.3, 0.3]), np.array([0.4, 0.2]))
    # Disk 2 ends below the capsule's reach (0.2 + 0.05 < 0.3): no gap to report.
    np.testing.assert_allclose(gaps[0], 1.0 - 0.05 - 0.3, atol=1e-12)
    assert gaps[1] == np.inf


def test_clearance_clips_a_tilted_capsule_at_the_disk_top():
    # The segment climbs from (0.2, 0, 0) to (1, 0, 0.8); a disk of height 0.35 sees it up to
    # z = 0.35 + 0.05, x = 0.6, so a disk at x = 1.2 is 0.6 away from it, not 0.2.
    segments = [((0.2, 0.0, 0.0), (1.0, 0.0, 0.8), 0.05)]
    xpos, xmat, size = capsules(*segments)
    gap = disk_clearances_nb(xpos, xmat, size, np.array([0]), np.array([[1.2, 0.0]]),
                             np.array([0.1]), np.array([0.35]))[0]
    np.testing.assert_allclose(gap, 0.6 - 0.05 - 0.1, atol=1e-12)


def test_clearance_is_the_smallest_over_capsules_and_matches_sampling():
    rng = np.random.default_rng(2)
    for _ in range(20):
        segments = [(rng.uniform([-1, -1, 0], [1, 1, 1]), rng.uniform([-1, -1, 0], [1, 1, 1]),
                     rng.uniform(0.01, 0.08)) for _ in range(4)]
        xpos, xmat, size = capsules(*segments)
        centres = rng.uniform(-1.5, 1.5, size=(3, 2))
        radii, heights = rng.uniform(0.05, 0.3, 3), rng.uniform(0.05, 0.8, 3)
        gaps = disk_clearances_nb(xpos, xmat, size, np.arange(4), centres, radii, heights)
        expected = [brute_clearance(segments, centres[j], radii[j], heights[j])
                    for j in range(3)]
        np.testing.assert_allclose(gaps, expected, atol=1e-4)


def test_disk_clearance_is_one_disk_of_the_kernel(world):
    model, data, ids = world
    # The wrapper only hands MuJoCo's arrays over: any geoms do (sizes read as ρ, ℓ).
    geoms = np.array([ids["lower"], ids["upper"]])
    expected = disk_clearances_nb(data.geom_xpos, data.geom_xmat, model.geom_size, geoms,
                                  np.array([[0.5, 0.5]]), np.array([0.1]), np.array([0.3]))[0]
    assert np.isfinite(expected)
    assert disk_clearance(model, data, geoms, np.array([0.5, 0.5]), 0.1, 0.3) == expected


def test_clearance_kernel_checks_its_inputs():
    xpos, xmat, size = capsules(((1.0, 0.0, 0.3), (1.0, 0.2, 0.7), 0.05))
    with pytest.raises(ValueError, match="mismatched"):
        disk_clearances_nb(xpos, xmat, size, np.array([0]), np.zeros((1, 3)),
                           np.ones(1), np.ones(1))
    with pytest.raises(ValueError, match="outside"):
        disk_clearances_nb(xpos, xmat, size, np.array([1]), np.zeros((1, 2)),
                           np.ones(1), np.ones(1))
