"""The contact metrics on a small hand-written world (no Cassie): signs, sums, friction, gaps."""

import mujoco
import numpy as np
import pytest

from safewalk.world.truth import box_geoms, contact_forces_on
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
