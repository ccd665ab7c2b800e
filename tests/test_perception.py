import math

import mujoco
import numpy as np
import pytest

from safewalk.scenario import Perception
from safewalk.world.perception import BoxObserver, BoxPerception
from safewalk.world.scene import BoxSpec, build_scene


@pytest.fixture(scope="module")
def scene():
    return build_scene([
        BoxSpec("a", (3.0, 0.0), 0.0, (0.3, 0.3, 0.3), 10.0, 0.5),
        BoxSpec("b", (3.0, 1.0), 0.7, (0.4, 0.2, 0.1), 5.0, 0.3),
    ])


def tumbling_state(scene):
    """Both boxes in the air with a tilted orientation and an arbitrary twist."""
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(7)
    for body in scene.box_bodies:
        joint = model.body_jntadr[body]
        qa, va = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        data.qpos[qa + 2] = 1.5
        quat = rng.normal(size=4)
        data.qpos[qa + 3:qa + 7] = quat / np.linalg.norm(quat)
        data.qvel[va:va + 6] = rng.normal(scale=2.0, size=6)
    mujoco.mj_forward(model, data)
    return data


def linear_velocity(model, data, body):
    """World-frame velocity of the body origin from MuJoCo itself."""
    vel = np.zeros(6)  # (angular, linear)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
    return vel[3:]


def test_noise_free_observation_is_the_truth(scene):
    model = scene.model
    data = tumbling_state(scene)
    obs = BoxObserver(model, scene.box_bodies, Perception(), np.random.default_rng(0)).observe(data)
    assert obs.time == data.time
    for i, body in enumerate(scene.box_bodies):
        np.testing.assert_allclose(obs.position[i], data.xpos[body], atol=1e-12)
        rot = data.xmat[body].reshape(3, 3)
        assert obs.yaw[i] == pytest.approx(math.atan2(rot[1, 0], rot[0, 0]), abs=1e-12)
        np.testing.assert_allclose(obs.linear_velocity[i], linear_velocity(model, data, body),
                                   atol=1e-12)


def test_upright_yaw_matches_the_scenario(scene):
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    obs = BoxObserver(model, scene.box_bodies, Perception(), np.random.default_rng(0)).observe(data)
    np.testing.assert_allclose(obs.yaw, [0.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(obs.position[:, :2], [[3.0, 0.0], [3.0, 1.0]], atol=1e-12)


def test_observation_is_current_after_a_step(scene):
    # After mj_step, data.xpos still holds the pose before the step; the observation must not.
    model = scene.model
    data = tumbling_state(scene)
    observer = BoxObserver(model, scene.box_bodies, Perception(), np.random.default_rng(0))
    for _ in range(20):
        mujoco.mj_step(model, data)
    obs = observer.observe(data)
    stale = data.xpos[list(scene.box_bodies)].copy()
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(obs.position, data.xpos[list(scene.box_bodies)], atol=1e-12)
    assert np.abs(stale - obs.position).max() > 1e-4
    for i, body in enumerate(scene.box_bodies):
        np.testing.assert_allclose(obs.linear_velocity[i], linear_velocity(model, data, body),
                                   atol=1e-12)


def test_observation_arrays_are_read_only(scene):
    data = tumbling_state(scene)
    obs = BoxObserver(scene.model, scene.box_bodies, Perception(),
                      np.random.default_rng(0)).observe(data)
    with pytest.raises(ValueError):
        obs.position[0, 0] = 1.0
    with pytest.raises(ValueError):
        obs.yaw[0] = 1.0


def test_noise_has_the_configured_sigma(scene):
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    # Box b near the yaw wrap, so noise crosses ±π and the wrap is exercised.
    qa = model.jnt_qposadr[model.body_jntadr[scene.box_bodies[1]]]
    yaw_b = math.pi - 0.01
    data.qpos[qa + 3:qa + 7] = [math.cos(yaw_b / 2), 0.0, 0.0, math.sin(yaw_b / 2)]
    data.qvel[model.jnt_dofadr[model.body_jntadr[scene.box_bodies[0]]]:][:6] = [
        0.2, -0.1, 0.05, 0.0, 0.0, 0.3]
    mujoco.mj_forward(model, data)
    truth = BoxObserver(model, scene.box_bodies, Perception(),
                        np.random.default_rng(0)).observe(data)
    noise = Perception(position_noise_m=0.02, velocity_noise_mps=0.05, yaw_noise_rad=0.1)
    observer = BoxObserver(model, scene.box_bodies, noise, np.random.default_rng(1))
    n = 4000
    obs = [observer.observe(data) for _ in range(n)]
    dpos = np.array([o.position for o in obs]) - truth.position
    dvel = np.array([o.linear_velocity for o in obs]) - truth.linear_velocity
    dyaw = np.array([o.yaw for o in obs]) - truth.yaw
    dyaw = np.mod(dyaw + math.pi, 2 * math.pi) - math.pi
    yaws = np.array([o.yaw for o in obs])
    assert yaws.min() >= -math.pi and yaws.max() < math.pi
    assert (yaws < 0).mean() > 0.4  # box b's noisy yaw wrapped to near −π
    # Sample std of n normals: relative standard error 1/√(2n) ≈ 1.1%; allow 5%.
    for err, sigma in ((dpos[..., :2], 0.02), (dvel[..., :2], 0.05), (dyaw, 0.1)):
        flat = err.reshape(n, -1)
        np.testing.assert_allclose(flat.std(axis=0), sigma, rtol=0.05)
        assert np.all(np.abs(flat.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    # Channels are independent: every pairwise correlation is at noise level (|r| < 4/√n).
    channels = np.column_stack([dpos[..., :2].reshape(n, -1), dvel[..., :2].reshape(n, -1), dyaw])
    corr = np.corrcoef(channels.T) - np.eye(channels.shape[1])
    assert np.abs(corr).max() < 4 / math.sqrt(n)
    # Vertical components are exact.
    assert np.all(dpos[..., 2] == 0.0) and np.all(dvel[..., 2] == 0.0)


def test_same_seed_same_observations(scene):
    data = tumbling_state(scene)
    noise = Perception(position_noise_m=0.01, velocity_noise_mps=0.02, yaw_noise_rad=0.05)

    def run(seed):
        observer = BoxObserver(scene.model, scene.box_bodies, noise, np.random.default_rng(seed))
        return [observer.observe(data) for _ in range(5)]

    first, again, other = run(3), run(3), run(4)
    for a, b, c in zip(first, again, other, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.yaw, b.yaw)
        np.testing.assert_array_equal(a.linear_velocity, b.linear_velocity)
        assert not np.array_equal(a.position, c.position)
    # Successive observations draw fresh noise.
    assert not np.array_equal(first[0].position, first[1].position)


def test_enabling_one_noise_leaves_the_others_samples_unchanged(scene):
    data = tumbling_state(scene)
    position_only = BoxObserver(scene.model, scene.box_bodies, Perception(position_noise_m=0.01),
                                np.random.default_rng(5)).observe(data)
    both = BoxObserver(scene.model, scene.box_bodies,
                       Perception(position_noise_m=0.01, yaw_noise_rad=0.1),
                       np.random.default_rng(5)).observe(data)
    np.testing.assert_array_equal(position_only.position, both.position)
    assert not np.array_equal(position_only.yaw, both.yaw)


def test_rejects_a_body_without_free_joint(scene):
    foot = scene.model.body("left-foot").id
    with pytest.raises(ValueError, match="left-foot"):
        BoxObserver(scene.model, [foot], Perception(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="not a free body"):
        BoxObserver(scene.model, [0], Perception(), np.random.default_rng(0))


def test_a_quaternion_off_unit_length_is_normalised_first(scene):
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    qa = [model.jnt_qposadr[model.body_jntadr[b]] for b in scene.box_bodies]
    yaw = 0.4
    data.qpos[qa[0] + 3:qa[0] + 7] = 3.0 * np.array([math.cos(yaw / 2), 0.0, 0.0,
                                                     math.sin(yaw / 2)])
    data.qpos[qa[1] + 3:qa[1] + 7] = 0.0  # degenerate: read as no rotation, as MuJoCo does
    obs = BoxObserver(model, scene.box_bodies, Perception(), np.random.default_rng(0)).observe(data)
    np.testing.assert_allclose(obs.yaw, [yaw, 0.0], atol=1e-12)


def test_perceived_half_depths_turn_with_the_box(scene):
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    sizes = [(0.3, 0.3), (0.4, 0.2)]
    observer = BoxObserver(model, scene.box_bodies, Perception(), np.random.default_rng(0))
    # Box b is turned by 0.7 rad: along the heading 0.7 its edges line up with the heading.
    along = BoxPerception(observer, sizes, heading=0.7)(data)
    np.testing.assert_allclose(along.half_depths[1], 0.2, atol=1e-12)
    np.testing.assert_allclose(along.half_sizes, 0.5 * np.array(sizes))
    across = BoxPerception(observer, sizes, heading=0.7 + math.pi / 2)(data)
    np.testing.assert_allclose(across.half_depths[1], 0.1, atol=1e-12)
    # Box a (yaw 0) seen along 45°: half the diagonal projection, (a + b)/(2√2).
    diagonal = BoxPerception(observer, sizes, heading=math.pi / 4)(data)
    np.testing.assert_allclose(diagonal.half_depths[0], 0.6 / (2 * math.sqrt(2)), atol=1e-12)
    np.testing.assert_allclose(diagonal.positions[:, :2], [[3.0, 0.0], [3.0, 1.0]], atol=1e-12)
