"""The runner's per-step account: what changes every simulation step, and what only with the
controller's record."""

import math

import mujoco
import numpy as np
import pytest

from safewalk.behaviour.command import REST, VelocityCommand
from safewalk.control.record import GaitSnapshot, TickRecord
from safewalk.gait.stepping import StepPlan
from safewalk.runner.metrics import TRACKING_NEAR_M, EpisodeAccount, step_metrics_nb
from safewalk.safety.filters.base import FilterResult
from safewalk.safety.planner import PlannerStep
from safewalk.world.scene import BoxSpec, build_scene


def test_step_kernel_keeps_maxima_minima_and_the_barrier():
    qpos = np.array([1.0, 2.0, 0.9])
    xpos = np.array([[0.0, 0.0, 0.0], [4.0, 6.0, 0.1], [1.0, 0.0, 0.1]])
    bodies, thresholds = np.array([1, 2]), np.array([1.0, 0.5])
    max_torque, h, min_h = np.array([3.0, 0.0, 1.0]), np.zeros(2), np.full((2, 2), np.inf)
    goal_sq = step_metrics_nb(np.array([-5.0, 2.0, 0.5]), max_torque, qpos, xpos, bodies,
                              thresholds, h, min_h, 1, np.array([4.0, -2.0]))
    np.testing.assert_array_equal(max_torque, [5.0, 2.0, 1.0])
    # h = |p − c|² − threshold: (9 + 16) − 1 and (0 + 4) − 0.5; only row 1 is touched.
    np.testing.assert_array_equal(h, [24.0, 3.5])
    np.testing.assert_array_equal(min_h, [[np.inf, np.inf], [24.0, 3.5]])
    assert goal_sq == 9.0 + 16.0
    xpos[2, :2] = [1.0, 3.0]  # closer to box 2, and into it
    step_metrics_nb(np.zeros(3), max_torque, qpos, xpos, bodies, thresholds, h, min_h, 1,
                    np.zeros(2))
    np.testing.assert_array_equal(min_h[1], [24.0, 0.5])
    # A NaN torque sticks, as np.maximum's would.
    step_metrics_nb(np.array([np.nan, 1.0, 1.0]), max_torque, qpos, xpos, bodies, thresholds,
                    h, min_h, 0, np.zeros(2))
    assert math.isnan(max_torque[0]) and max_torque[1] == 2.0
    step_metrics_nb(np.zeros(3), max_torque, qpos, xpos, bodies, thresholds, h, min_h, 0,
                    np.zeros(2))
    assert math.isnan(max_torque[0])
    with pytest.raises(ValueError, match="mismatched"):
        step_metrics_nb(np.zeros(2), max_torque, qpos, xpos, bodies, thresholds, h, min_h, 0,
                        np.zeros(2))
    with pytest.raises(ValueError, match="outside"):
        step_metrics_nb(np.zeros(3), max_torque, qpos, xpos, np.array([1, 3]), thresholds, h,
                        min_h, 0, np.zeros(2))


@pytest.fixture(scope="module")
def scene():
    return build_scene([BoxSpec("a", (2.0, 0.0), 0.0, (0.3, 0.3, 0.3), 5.0, 0.5),
                        BoxSpec("b", (2.0, 1.0), 0.0, (0.3, 0.3, 0.3), 5.0, 0.5)])


def record(step_count, probing, dob=None, plan_at=None, plan_h=(0.0, 0.0)):
    gait = GaitSnapshot("walk", 0, step_count, np.array([0.1 * step_count, 0.0]),
                        np.array([float(step_count), 0.5]), None)
    step = StepPlan(0.1, 0.0, (0.02 * step_count, -0.01)) if dob is not None else None
    command = REST
    if plan_at is not None:
        zero = np.zeros(2)
        plan = PlannerStep(zero, np.array(plan_at, float), zero, zero,
                           FilterResult(zero, "ok", (0.0,), (), (False,)), np.array(plan_h),
                           ((0, 1),), np.zeros(0))
        command = VelocityCommand(zero, "goal", plan, None, None, None)
    return TickRecord(0.0, 0.0, gait, np.zeros(3), command, step, None, None, dob, probing, None)


def account_for(scene, tolerance=5.0):
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    account = EpisodeAccount(scene, data, np.array([0.0, 0.0]), tolerance, [0.5, 0.5],
                             [0.2, 0.2], [0.3, 0.3], log_every=1000)
    return account, data


def test_record_work_happens_once_per_record(scene):
    account, _ = account_for(scene)
    first, second = record(1, True, dob=(0.01, 0.03)), record(2, False, dob=(0.05, -0.02))
    tau = np.zeros(scene.model.nu)
    for tick in range(1, 6):
        account.update(tick, 1, first, tau, False, np.zeros(3))
    for tick in range(6, 9):
        account.update(tick, 1, second, tau, tick == 7, np.zeros(3))
    metrics = account.metrics
    # One footstep per record whose step count moved, not one per simulation step.
    assert metrics.step_lengths_x == [0.1, 0.2]
    assert [f[1:] for f in metrics.footsteps] == [(0.1, 1.0, 0.5), (0.2, 2.0, 0.5)]
    np.testing.assert_array_equal(metrics.max_dob_correction, [0.04, 0.01])
    np.testing.assert_array_equal(metrics.max_dob_estimate, [0.05, 0.03])
    assert metrics.ticks == 8 and metrics.saturated_ticks == 1


def test_barrier_minima_follow_the_pelvis_every_step_per_phase(scene):
    account, data = account_for(scene)
    probing, walking = record(0, True), record(0, False)
    tau = np.zeros(scene.model.nu)
    box_a = data.xpos[scene.box_bodies[0], :2].copy()
    # Pelvis 1.0, then 0.3 m from box a while probing, then 0.8 m from it after probing.
    for tick, (rec, distance) in enumerate([(probing, 1.0), (probing, 0.3), (walking, 0.8),
                                            (walking, 0.9)], start=1):
        data.qpos[0:2] = box_a - [distance, 0.0]
        account.update(tick, 1, rec, tau, False, np.zeros(3))
    metrics = account.metrics
    assert metrics.min_h_probing["a"] == pytest.approx(0.3 ** 2 - 0.5)
    assert metrics.min_h["a"] == pytest.approx(0.8 ** 2 - 0.5)
    assert list(metrics.min_h) == ["a", "b"]
    assert metrics.min_h["b"] == pytest.approx(0.8 ** 2 + 1.0 - 0.5)


def test_the_tracking_lag_is_sampled_where_the_plan_rides_its_barrier(scene):
    account, data = account_for(scene)
    tau = np.zeros(scene.model.nu)
    a, b = (data.xpos[body, :2].copy() for body in scene.box_bodies)
    rho = 0.6  # the planner's keep-out radius about each box [m]

    def h(distance):  # the planner's barrier at that distance from a box [m²]
        return distance * distance - rho * rho

    far_from_b = h(math.dist(a, b) + 1.0)
    # (probing, pelvis distance to a, plan distance to a); the plan in line beyond the pelvis.
    samples = [(True, 0.5, 0.6),                         # probing: not sampled
               (False, 0.4, rho + TRACKING_NEAR_M + 0.01),  # the plan clear of its barrier
               (False, 0.55, rho + 0.02),                  # 0.07 m nearer than the plan
               (False, 0.65, rho + 0.03)]                  # the pelvis behind the plan
    for tick, (probing, pelvis, plan) in enumerate(samples, start=1):
        data.qpos[0:2] = a - [pelvis, 0.0]
        account.update(tick, 1, record(0, probing, plan_at=a - [plan, 0.0],
                                       plan_h=(h(plan), far_from_b)), tau, False, np.zeros(3))
    lag = account.metrics.max_tracking_lag
    assert lag["a"] == pytest.approx(0.07)
    assert lag["b"] == -math.inf  # its barrier never constrained the plan


def test_the_goal_is_reached_at_the_tolerance_and_not_beyond(scene):
    account, data = account_for(scene, tolerance=5.0)
    rec, tau = record(0, False), np.zeros(scene.model.nu)
    data.qpos[0:2] = [3.0, 4.0 + 1e-9]  # 5 + 8e-10 m: within the scalar slack, still out
    data.time = 1.0
    account.update(1, 1, rec, tau, False, np.zeros(3))
    assert account.metrics.reached_time is None
    data.qpos[0:2] = [3.0, 4.0]  # exactly at the tolerance
    data.time = 2.0
    account.update(2, 1, rec, tau, False, np.zeros(3))
    data.qpos[0:2] = [0.0, 0.0]
    data.time = 3.0
    account.update(3, 1, rec, tau, False, np.zeros(3))
    assert account.metrics.reached_time == 2.0


def test_a_log_row_per_log_period_whatever_the_steps_per_tick(scene):
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    account = EpisodeAccount(scene, data, np.array([0.0, 0.0]), 5.0, [0.5, 0.5], [0.2, 0.2],
                             [0.3, 0.3], log_every=20)
    rec, tau = record(1, False), np.zeros(scene.model.nu)
    for last in range(3, 80, 4):  # ticks of 4 steps: steps 0–3, 4–7, …, 76–79
        account.update(last, 4, rec, tau, False, np.zeros(3))
    # Steps 0, 20, 40 and 60 start log periods; the ticks holding them (last steps 3, 23, 43,
    # 63) write the rows.
    assert len(account.log["t"]) == 4
