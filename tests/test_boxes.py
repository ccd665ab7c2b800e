"""The boxes of the real scene in MuJoCo: the box–floor μ, the feet's μ, rest, contact forces."""

import math

import mujoco
import numpy as np
import pytest

from safewalk.world.scene import BoxSpec, build_scene
from safewalk.world.truth import box_geoms, robot_box_forces
from truth_checks import (
    box_floor_friction_coefficients,
    floor_box_forces,
    foot_box_forces,
    foot_floor_friction_coefficients,
)

G = 9.81
MASS = 10.0
SETTLE_S = 0.1  # rest before a push, so the push starts from the settled contact
PUSH_S = 1.0
FIT_FROM_S = 0.2  # start of the acceleration fit after the push begins (start-up transient)
DIAGONAL = math.pi / 4

# Boxes pushed at COM height by a constant force F = ratio · μ m g along the heading.
# Name: (μ, heading [rad], ratio). Spaced 2.5 m apart sideways, far from the robot.
PUSHED = {
    "mu30-x": (0.3, 0.0, 1.5),
    "mu30-diag": (0.3, DIAGONAL, 1.5),
    "mu60-x": (0.6, 0.0, 1.5),
    "mu60-diag": (0.6, DIAGONAL, 1.5),
    "stuck30-diag": (0.3, DIAGONAL, 0.7),
    "stuck60-x": (0.6, 0.0, 0.7),
}


def reset(scene):
    data = mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(scene.model, data, scene.model.key("home").id)
    return data


def free_joint(model, body):
    joint = model.body_jntadr[body]
    return int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])


def push_experiment(cone):
    """Push every box of PUSHED for PUSH_S; sample time, positions and velocities per step."""
    boxes = [BoxSpec(name, (3.0, 2.5 * i), 0.0, (0.3, 0.3, 0.3), MASS, mu)
             for i, (name, (mu, _, _)) in enumerate(PUSHED.items())]
    scene = build_scene(boxes)
    model = scene.model
    model.opt.cone = cone
    data = reset(scene)
    for _ in range(round(SETTLE_S / model.opt.timestep)):
        mujoco.mj_step(model, data)
    mu_seen = {name: box_floor_friction_coefficients(model, data, geom)
               for name, geom in zip(PUSHED, box_geoms(model, scene.box_bodies), strict=True)}
    adr = [free_joint(model, body) for body in scene.box_bodies]
    for body, (mu, heading, ratio) in zip(scene.box_bodies, PUSHED.values(), strict=True):
        data.xfrc_applied[body, :3] = ratio * mu * MASS * G * np.array(
            [math.cos(heading), math.sin(heading), 0.0])
    t0 = data.time
    times, pos, vel = [], [], []
    for _ in range(round(PUSH_S / model.opt.timestep)):
        mujoco.mj_step(model, data)
        times.append(data.time - t0)
        pos.append([data.qpos[qa:qa + 3].copy() for qa, _ in adr])
        vel.append([data.qvel[va:va + 3].copy() for _, va in adr])
    return {"t": np.array(times), "pos": np.array(pos), "vel": np.array(vel),
            "mu_seen": mu_seen}


@pytest.fixture(scope="module")
def elliptic():
    return push_experiment(mujoco.mjtCone.mjCONE_ELLIPTIC)


def fitted_mu(run, name):
    """μ̂ = (F − m a)/(m g), a the slope of the speed along the push over the sliding window."""
    mu, heading, ratio = PUSHED[name]
    i = list(PUSHED).index(name)
    along = run["vel"][:, i] @ [math.cos(heading), math.sin(heading), 0.0]
    window = run["t"] >= FIT_FROM_S
    accel = np.polyfit(run["t"][window], along[window], 1)[0]
    return (ratio * mu * MASS * G - MASS * accel) / (MASS * G)


@pytest.mark.parametrize("name", ["mu30-x", "mu30-diag", "mu60-x", "mu60-diag"])
def test_sliding_box_recovers_the_scenario_mu(elliptic, name):
    mu = PUSHED[name][0]
    # Measured: within 0.5% in both directions (the chatter averages out over 0.8 s).
    assert fitted_mu(elliptic, name) == pytest.approx(mu, rel=0.03)
    seen = elliptic["mu_seen"][name]
    assert seen.size >= 3 and np.all(seen == mu)
    # It really slid (about 0.5 μ g t²/2: 0.7 m at μ = 0.3, 1.5 m at μ = 0.6).
    i = list(PUSHED).index(name)
    assert np.linalg.norm(elliptic["pos"][-1, i] - elliptic["pos"][0, i]) > 0.5


def test_pyramidal_cone_would_be_wrong_at_45_degrees():
    # The control that makes the diagonal cases above meaningful: the default pyramidal cone
    # lets the box slide at a lower effective μ off the axes (docs/design.md §3).
    pyramidal = push_experiment(mujoco.mjtCone.mjCONE_PYRAMIDAL)
    assert fitted_mu(pyramidal, "mu60-x") == pytest.approx(0.6, rel=0.03)
    assert fitted_mu(pyramidal, "mu60-diag") < 0.85 * 0.6


@pytest.mark.parametrize("name", ["stuck30-diag", "stuck60-x"])
def test_box_under_a_force_below_mu_m_g_does_not_slide(elliptic, name):
    i = list(PUSHED).index(name)
    # MuJoCo's soft friction creeps at a steady ≈ 66 µs · F/m (measured 0.14 and 0.32 mm/s
    # here, for any mass): far below sliding speeds, but a static probe held for 10 s would
    # see millimetres.
    shift = elliptic["pos"][:, i] - elliptic["pos"][0, i]
    assert np.linalg.norm(shift, axis=1).max() < 1e-3
    assert np.abs(elliptic["vel"][-200:, i]).max() < 1e-3


def test_feet_keep_mu_one_and_boxes_keep_theirs():
    scene = build_scene([BoxSpec("a", (2.0, 0.5), 0.3, (0.3, 0.3, 0.3), 5.0, 0.45)])
    model = scene.model
    data = reset(scene)
    for _ in range(20):
        mujoco.mj_step(model, data)
    feet = foot_floor_friction_coefficients(model, data, scene.layout.foot_geoms)
    assert feet.size >= 2 and np.all(feet == 1.0)
    box = box_floor_friction_coefficients(model, data, box_geoms(model, scene.box_bodies)[0])
    assert box.size >= 3 and np.all(box == 0.45)


@pytest.fixture(scope="module")
def resting():
    """The paper's boxes (one yawed), moved clear of the robot, after 1 s at rest."""
    scene = build_scene([
        BoxSpec("heavy", (2.0, -0.4), 0.0, (0.3, 0.3, 0.3), 15.0, 0.5),
        BoxSpec("light", (2.0, 0.4), 0.6, (0.3, 0.3, 0.3), 5.0, 0.5),
    ])
    data = reset(scene)
    start = data.qpos.copy()
    for _ in range(round(1.0 / scene.model.opt.timestep)):
        mujoco.mj_step(scene.model, data)
    return scene, data, start


def test_boxes_resting_at_start_stay_put(resting):
    scene, data, start = resting
    for body in scene.box_bodies:
        qa, va = free_joint(scene.model, body)
        assert np.linalg.norm(data.qpos[qa:qa + 3] - start[qa:qa + 3]) < 2e-3
        # Orientation: |⟨q, q0⟩| = cos(angle/2); allow 0.1°.
        assert abs(data.qpos[qa + 3:qa + 7] @ start[qa + 3:qa + 7]) > math.cos(math.radians(0.05))
        assert np.abs(data.qvel[va:va + 6]).max() < 1e-3


def test_floor_carries_a_resting_box_weight(resting):
    scene, data, _ = resting
    forces = floor_box_forces(scene.model, data, box_geoms(scene.model, scene.box_bodies))
    weights = np.array([15.0, 5.0]) * G
    np.testing.assert_allclose(forces[:, 2], weights, rtol=0.01)
    assert np.abs(forces[:, :2]).max() < 0.01 * weights.min()


def test_foot_box_force_is_zero_apart_and_pushes_back_in_contact():
    # A 2 kg, 10 cm box on a frictionless floor, 2 mm in front of the left foot's toe, pushed
    # toward the foot with 20 N. The robot is held at its home pose (re-set after every step)
    # so the foot is an immovable wall; the test is about the force bookkeeping, not balance.
    scene = build_scene([
        BoxSpec("touch", (0.10 + 0.05 + 0.002, 0.135), 0.0, (0.1, 0.1, 0.1), 2.0, 0.0),
        BoxSpec("apart", (2.0, 0.0), 0.0, (0.3, 0.3, 0.3), 5.0, 0.5),
    ])
    model = scene.model
    data = reset(scene)
    geoms = box_geoms(model, scene.box_bodies)
    feet, robot = scene.layout.foot_geoms, scene.layout.robot_geoms
    nq_robot = model.jnt_qposadr[model.body_jntadr[scene.box_bodies[0]]]
    nv_robot = model.jnt_dofadr[model.body_jntadr[scene.box_bodies[0]]]
    home = data.qpos[:nq_robot].copy()
    mujoco.mj_step(model, data)
    assert np.array_equal(foot_box_forces(model, data, feet, geoms), np.zeros((2, 3)))
    assert np.array_equal(robot_box_forces(model, data, robot, geoms), np.zeros((2, 3)))

    push = np.array([-20.0, 0.0, 0.0])
    data.xfrc_applied[scene.box_bodies[0], :3] = push
    for _ in range(round(0.4 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        data.qpos[:nq_robot] = home
        data.qvel[:nv_robot] = 0.0
    on_box = robot_box_forces(model, data, robot, geoms)
    np.testing.assert_array_equal(foot_box_forces(model, data, feet, geoms), on_box)
    # The foot pushes back (+x) with the whole push: the floor has no friction.
    assert on_box[0, 0] == pytest.approx(20.0, rel=0.02)
    assert np.array_equal(on_box[1], np.zeros(3))
    # Newton on the box at rest: foot + floor + push + weight = 0 (the foot also carries part
    # of the weight here: the box tilts onto the toe's round end).
    floor = floor_box_forces(model, data, geoms)[0]
    np.testing.assert_allclose(on_box[0] + floor + push + [0, 0, -2.0 * G], 0.0, atol=0.3)
