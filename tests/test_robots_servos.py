"""The joint PD servos apply the 2 kHz discrete PD law, step by step, clipped alike."""

import mujoco
import numpy as np
import pytest

from safewalk.control.factory import build_controller
from safewalk.methods import METHODS
from safewalk.robots.servos import PdServos, make_pd_servos
from safewalk.scenario import load_scenario
from safewalk.world.scene import BoxSpec, build_scene


def discrete_pd(targets, elapsed, data, robot):
    """The law the servos implement, written out: τ = clip(K_p e + K_d ė + τ_ff, ±τ_max)."""
    q, qdot = data.qpos[robot.motor_qpos], data.qvel[robot.motor_dofs]
    torque = (targets.kp * (targets.q_des + targets.qdot_des * elapsed - q)
              + targets.kd * (targets.qdot_des - qdot) + targets.tau_ff)
    limit = robot.gear * robot.ctrl_max
    return np.clip(torque, -limit, limit), bool(np.any(np.abs(torque) > limit))


def walk(scenario_name, seconds, check):
    """Run the controller step by step, calling ``check`` with each step's reference torque."""
    scenario = load_scenario(scenario_name)
    scene = build_scene([BoxSpec.from_obstacle(o) for o in scenario.obstacles])
    controller = build_controller(scene, scenario, METHODS["cbf"])
    model, data = scene.model, mujoco.MjData(scene.model)
    data.qpos[:] = scene.home_qpos(scenario.start, scenario.start_yaw)
    mujoco.mj_forward(model, data)
    mujoco.mj_step1(model, data)
    controller.reset(data)
    dt = model.opt.timestep
    for _ in range(round(seconds / dt) // controller.control_every):
        controller.tick(data)
        targets = controller.record.targets
        for k in range(controller.control_every):
            expected = discrete_pd(targets, k * dt, data, controller.robot)
            if k == 0:
                mujoco.mj_step2(model, data)
            else:
                mujoco.mj_step(model, data)
            controller.read_motors(data)
            check(expected, controller.tau, controller.saturated)
        mujoco.mj_step1(model, data)
    return controller


def test_servo_torques_equal_the_discrete_pd_on_a_walking_trajectory():
    steps = []

    def check(expected, tau, saturated):
        np.testing.assert_allclose(tau, expected[0], rtol=1e-12, atol=1e-9)
        assert saturated == expected[1]
        steps.append(float(np.max(np.abs(tau))))

    walk("flat", 2.0, check)  # the shift and the first steps
    assert len(steps) == 4000 and max(steps) > 10.0  # torques that matter, every step checked


def test_servos_clip_at_the_motor_limits_like_the_discrete_law():
    scene = build_scene()
    model, data = scene.model, mujoco.MjData(scene.model)
    data.qpos[:] = scene.home_qpos((0.0, 0.0), 0.0)
    mujoco.mj_forward(model, data)
    robot = scene.biped()
    robot.update(data)
    servos = PdServos(model, robot.gear, robot.ctrl_max)
    rng = np.random.default_rng(3)
    kp, kd = rng.uniform(100, 3000, 10), rng.uniform(1, 60, 10)
    q_des = data.qpos[robot.motor_qpos] + rng.normal(scale=0.5, size=10)
    qdot_des, tau_ff = rng.normal(size=10), rng.normal(scale=40, size=10)
    mujoco.mj_step1(model, data)
    torque = (kp * (q_des - data.qpos[robot.motor_qpos])
              + kd * (qdot_des - data.qvel[robot.motor_dofs]) + tau_ff)
    servos.command(data, kp, kd, q_des, qdot_des, tau_ff)
    mujoco.mj_step2(model, data)
    servos.read(data)
    limit = robot.gear * robot.ctrl_max
    assert np.any(np.abs(torque) > limit)  # the clip is exercised
    np.testing.assert_allclose(servos.tau, np.clip(torque, -limit, limit), rtol=1e-12, atol=1e-9)
    assert servos.saturated


def test_servos_refuse_an_implicit_integrator():
    scene = build_scene()
    model = scene.model
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    robot = scene.biped()
    with pytest.raises(ValueError, match="Euler"):
        PdServos(model, robot.gear, robot.ctrl_max)


def test_servo_conversion_keeps_the_motor_limits():
    scene = build_scene()
    model = scene.model
    assert np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_INTEGRATOR)
    assert not np.any(model.actuator_ctrllimited) and np.all(model.actuator_forcelimited)
    spec = mujoco.MjSpec.from_string("""
        <mujoco><worldbody><body><joint name="j"/><geom size="0.1"/></body></worldbody>
        <actuator><motor joint="j" gear="7" ctrlrange="-2 3"/></actuator></mujoco>""")
    make_pd_servos(spec)
    converted = spec.compile()
    np.testing.assert_array_equal(converted.actuator_forcerange[0], [-2.0, 3.0])
    assert converted.actuator_gear[0, 0] == 7.0
