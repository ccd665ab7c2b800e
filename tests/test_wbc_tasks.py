"""The whole-body controller's task rows: the orientation error against MuJoCo's log map, and
the rows against their definitions written out in numpy."""

import math

import mujoco
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from safewalk.geometry import yaw_quat
from safewalk.wbc.tasks import pelvis_rows_nb, quat_error_nb, single_support_rows_nb


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


quats = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(unit)


def mujoco_error(q_des, q):
    local = np.zeros(3)
    mujoco.mju_subQuat(local, q_des, q)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    return mat.reshape(3, 3) @ local


@settings(deadline=None)  # the first call compiles the kernel
@given(quats, quats)
def test_quat_error_is_mujocos_log_map_in_the_world_frame(q_des, q):
    out = np.empty(3)
    quat_error_nb(q_des, q, out)
    np.testing.assert_allclose(out, mujoco_error(q_des, q), atol=1e-12)


def test_quat_error_of_a_yaw_rotation_and_of_none():
    out = np.empty(3)
    quat_error_nb(yaw_quat(0.3), yaw_quat(0.1), out)
    np.testing.assert_allclose(out, [0.0, 0.0, 0.2], atol=1e-12)
    quat_error_nb(yaw_quat(0.1), yaw_quat(0.1), out)
    np.testing.assert_array_equal(out, np.zeros(3))
    quat_error_nb(yaw_quat(math.pi - 0.1), yaw_quat(-math.pi + 0.1), out)  # the short way
    np.testing.assert_allclose(out, [0.0, 0.0, -0.2], atol=1e-12)


def test_single_support_rows_are_their_definitions():
    rng = np.random.default_rng(3)
    nv = 38
    q_pelvis, q_des = unit(rng.normal(size=4)), unit(rng.normal(size=4))
    q_foot, q_foot_des = unit(rng.normal(size=4)), unit(rng.normal(size=4))
    jp, jr, com_jac = rng.normal(size=(3, nv)), rng.normal(size=(3, nv)), rng.normal(size=(3, nv))
    fjp, fjr = rng.normal(size=(3, nv)), rng.normal(size=(3, nv))
    qvel = rng.normal(size=nv)
    axes = np.array([[0.0, 0.0, 1.0], [-0.6, 0.8, 0.0]])
    p_des, v_des, p = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    task, error, velocity = np.zeros((11, nv)), np.zeros(11), np.zeros(11)
    swing_error = single_support_rows_nb(q_des, q_pelvis, jp, jr, qvel, com_jac, 0.8, 0.1,
                                         0.85, 0.05, 0.03, p_des, v_des, p, q_foot_des, q_foot,
                                         axes, fjp, fjr, task, error, velocity)
    np.testing.assert_allclose(task, np.vstack((jp[:2], com_jac[2:3], jr, fjp, axes @ fjr)))
    expected = np.concatenate((
        [0.0, 0.0, 0.85 - 0.8 - 0.05 * 0.1],
        mujoco_error(q_des, q_pelvis) - 0.03 * (jr @ qvel), p_des - p,
        axes @ mujoco_error(q_foot_des, q_foot)))
    np.testing.assert_allclose(error, expected, atol=1e-12)
    np.testing.assert_allclose(velocity, np.concatenate((jp[:2] @ qvel, np.zeros(4), v_des,
                                                         np.zeros(2))), atol=1e-12)
    assert swing_error == np.linalg.norm(p_des - p)
    # The pelvis rows alone, at another offset.
    task2, error2 = np.zeros((6, nv)), np.zeros(6)
    pelvis_rows_nb(q_des, q_pelvis, jr, qvel, 0.03, task2, error2, 3)
    np.testing.assert_allclose(task2[3:], jr)
    np.testing.assert_allclose(error2[3:], expected[3:6], atol=1e-12)
    assert not task2[:3].any() and not error2[:3].any()
