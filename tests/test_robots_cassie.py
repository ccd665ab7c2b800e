"""CassieBiped: Jacobians against finite differences, loop rows, the projection IK on the real
model, the rigid leg map; the registry entry; and where the model is found (MENAGERIE_ROOT)."""

import os

import mujoco
import numpy as np
import pytest

from safewalk.robots import ROBOTS
from safewalk.robots.cassie import CassieBiped, ModelNotFoundError
from safewalk.robots.cassie.model import cassie_dir, menagerie_root
from safewalk.wbc.tasks import quat_error_nb
from safewalk.world.scene import build_scene
from wbc_reference import nullspace_basis, projected_ik


@pytest.fixture(scope="module")
def setup():
    scene = build_scene()
    model = scene.model
    kin = CassieBiped(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.layout.home_key)
    rng = np.random.default_rng(3)
    # A generic pose near home: perturb the leg joints a little.
    dq = np.zeros(model.nv)
    dq[6:] = rng.normal(scale=0.05, size=model.nv - 6)
    mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
    mujoco.mj_forward(model, data)
    return scene, kin, data


def _perturbed(model, data, dof, eps):
    copy = mujoco.MjData(model)
    copy.qpos[:] = data.qpos
    dq = np.zeros(model.nv)
    dq[dof] = eps
    mujoco.mj_integratePos(model, copy.qpos, dq, 1.0)
    mujoco.mj_forward(model, copy)
    return copy


def _loop_residual(model, data, kin):
    out = []
    for leg in kin.index.legs:
        for eq in (leg.achilles_eq, leg.plantar_eq):
            b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
            p1 = data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 0:3]
            p2 = data.xpos[b2] + data.xmat[b2].reshape(3, 3) @ model.eq_data[eq, 3:6]
            out.append(p1 - p2)
    return np.concatenate(out)


def test_jacobians_match_finite_differences(setup):
    scene, kin, data = setup
    model = scene.model
    kin.update(data)
    com, foot = kin.com.copy(), kin.foot_pos.copy()
    com_jac, foot_jac = kin.com_jac.copy(), kin.foot_jac_pos.copy()
    eps = 1e-6
    for dof in range(model.nv):
        moved = _perturbed(model, data, dof, eps)
        kin.update(moved)
        np.testing.assert_allclose((kin.com - com) / eps, com_jac[:, dof], atol=1e-4)
        np.testing.assert_allclose((kin.foot_pos - foot) / eps, foot_jac[:, :, dof], atol=1e-4)
    kin.update(data)


def test_line_foot_rows_are_the_foot_jacobians_about_the_line_axes(setup):
    scene, kin, data = setup
    kin.update(data)
    for leg in range(2):
        pos, rot, line = kin.foot_jac_pos[leg], kin.foot_jac_rot[leg], kin.foot_line[leg]
        assert line[2] == 0.0 and np.linalg.norm(line) == pytest.approx(1.0)
        pitch_axis = np.cross([0.0, 0.0, 1.0], line)  # z × line, horizontal, normal to it
        axes = kin.foot_orientation_rows(leg)
        np.testing.assert_allclose(axes, [[0.0, 0.0, 1.0], pitch_axis], atol=1e-15)
        np.testing.assert_allclose(kin.contact_rows(leg),
                                   np.vstack((pos, axes @ rot)), atol=1e-14)
        np.testing.assert_allclose(kin.feedforward_extra_rows(leg), (line @ rot)[None, :],
                                   atol=1e-14)
        out = np.full((5, scene.model.nv), np.nan)
        assert kin.contact_rows(leg, out=out) is out and np.array_equal(out,
                                                                        kin.contact_rows(leg))
        np.testing.assert_array_equal(kin.contact_rows(leg, full=True), np.vstack((pos, rot)))


def test_loop_rows_are_the_connect_jacobian(setup):
    scene, kin, _ = setup
    model = scene.model
    # The loops must be closed for the plantar row to be redundant: use the home pose.
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.layout.home_key)
    mujoco.mj_forward(model, data)
    kin.update(data)
    loop = kin.holonomic_rows.copy()
    residual = _loop_residual(model, data, kin)
    assert np.linalg.matrix_rank(loop) == 10
    eps = 1e-7
    full = np.zeros((12, model.nv))
    for dof in range(model.nv):
        moved = _perturbed(model, data, dof, eps)
        full[:, dof] = (_loop_residual(model, moved, kin) - residual) / eps
    # Achilles rows (3 per leg) equal the finite difference of the connect residual.
    np.testing.assert_allclose(loop[0:3], full[0:3], atol=1e-4)
    np.testing.assert_allclose(loop[5:8], full[6:9], atol=1e-4)
    # The 12 connect rows have two near-zero singular values, one per plantar four-bar (the
    # row along the foot-joint axis), which the kept 10 rows do not have: they stay well
    # conditioned for the QR of the null-space basis.
    full_sv = np.linalg.svd(full, compute_uv=False)
    kept_sv = np.linalg.svd(loop, compute_uv=False)
    assert full_sv[10] < 1e-2 * full_sv[0]
    assert kept_sv[-1] > 5e-2 * kept_sv[0]
    kin.update(data)


def test_ik_reaches_swing_target_and_keeps_loops_closed():
    scene = build_scene()
    model = scene.model
    kin = CassieBiped(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.layout.home_key)
    mujoco.mj_forward(model, data)
    kin.update(data)
    stance, swing = 1, 0
    target = kin.foot_pos[swing] + np.array([0.08, 0.03, 0.10])
    pelvis_q = data.qpos[3:7].copy()
    stance_foot = kin.foot_pos[stance].copy()
    loops0 = np.abs(_loop_residual(model, data, kin)).max()
    for _ in range(30):
        kin.update(data)
        task = np.vstack((kin.pelvis_jac_pos, kin.pelvis_jac_rot, kin.foot_jac_pos[swing]))
        rotation = np.empty(3)
        quat_error_nb(pelvis_q, data.qpos[3:7], rotation)
        err = np.concatenate((np.zeros(3), rotation,
                              target - kin.foot_pos[swing]))
        constraints = np.vstack((kin.holonomic_rows, kin.frozen_rows,
                                 kin.contact_rows(stance)))
        sol = projected_ik(task, nullspace_basis(constraints), err, np.zeros(len(err)))
        mujoco.mj_integratePos(model, data.qpos, sol.dq, 1.0)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
    kin.update(data)
    assert np.linalg.norm(kin.foot_pos[swing] - target) < 1e-4
    assert np.linalg.norm(kin.foot_pos[stance] - stance_foot) < 1e-3
    # Loop closures stay closed to second order in the (0.14 m) motion.
    assert np.abs(_loop_residual(model, data, kin)).max() < loops0 + 1e-3
    springs = data.qpos[np.concatenate([leg.spring_qpos for leg in kin.index.legs])]
    np.testing.assert_allclose(springs, 0.0, atol=1e-3)


def test_swing_motor_jacobian_moves_the_tarsus_with_the_knee(setup):
    scene, kin, data = setup
    model = scene.model
    kin.update(data)
    for leg_index, leg in enumerate(kin.index.legs):
        jac, foot = kin.swing_motor_jacobian(leg_index), kin.foot_pos[leg_index].copy()
        assert jac.shape == (3, 5)
        eps = 1e-6
        for column, dof in enumerate(leg.motor_dofs):
            dq = np.zeros(model.nv)
            dq[dof] = eps
            if column == 3:  # the knee drives the tarsus through the rigid achilles loop
                knee = data.qpos[leg.knee_qpos]
                dq[leg.tarsus_dof] = kin.rigid_map(knee + eps) - kin.rigid_map(knee)
            moved = mujoco.MjData(model)
            moved.qpos[:] = data.qpos
            mujoco.mj_integratePos(model, moved.qpos, dq, 1.0)
            mujoco.mj_forward(model, moved)
            kin.update(moved)
            np.testing.assert_allclose((kin.foot_pos[leg_index] - foot) / eps, jac[:, column],
                                       atol=1e-4)
        kin.update(data)


def test_rigid_leg_map_is_close_to_knee_plus_tarsus_constant(setup):
    _, kin, _ = setup
    knees = np.linspace(-2.0, -0.9, 12)
    total = np.degrees(knees + np.array([kin.rigid_map(k) for k in knees]))
    assert np.all((total > 11.0) & (total < 13.5))  # tarsus + knee ≈ 11.4–12.9° (measured)


def test_the_registry_holds_cassie_and_its_layout_matches_the_biped():
    assert set(ROBOTS) == {"cassie"}
    scene = build_scene()
    layout = ROBOTS["cassie"].layout(scene.model)
    biped = scene.biped()
    assert layout.robot_nv == biped.robot_nv == scene.model.nv == 32
    assert biped.nu == 10 and biped.mass == pytest.approx(33.3, abs=0.1)
    assert len(layout.foot_geoms) == 2 and set(layout.foot_geoms) <= set(layout.robot_geoms)
    assert biped.holonomic_rows.shape == (10, scene.model.nv)
    assert biped.frozen_rows.shape == (4, scene.model.nv)
    # Line feet: 5 IK contact rows, the roll row on top in the feed-forward; the passive toe.
    assert biped.contact_rows(0).shape == (5, scene.model.nv)
    assert biped.contact_rows(0, full=True).shape == (6, scene.model.nv)
    assert biped.feedforward_extra_rows(0).shape == (1, scene.model.nv)
    assert biped.passive_motors(1).sum() == 1 and biped.passive_motors(1)[9]
    assert not biped.passive_motors(None).any()
    assert [biped.leg_motors(leg) for leg in (0, 1)] == [slice(0, 5), slice(5, 10)]


def test_a_relative_menagerie_root_is_resolved_to_an_absolute_folder(monkeypatch, tmp_path):
    shared = menagerie_root()
    if shared is None:
        pytest.skip("MENAGERIE_ROOT is unset: the model comes from the download cache")
    tmp_path = tmp_path.resolve()  # relpath is lexical: no symlink in the way
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MENAGERIE_ROOT", os.path.relpath(shared, tmp_path))
    found = cassie_dir()
    # Absolute, so it stays right after a chdir (and in a worker started elsewhere).
    assert found.is_absolute() and found == shared / "agility_cassie"
    monkeypatch.chdir(tmp_path.parent)
    assert (found / "scene.xml").is_file()


def test_a_missing_model_names_the_resolved_root(monkeypatch, tmp_path):
    tmp_path = tmp_path.resolve()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MENAGERIE_ROOT", "no/such/menagerie")
    with pytest.raises(ModelNotFoundError) as err:
        cassie_dir()
    message = str(err.value)
    assert f"{tmp_path / 'no' / 'such' / 'menagerie'} (from MENAGERIE_ROOT=no/such/menagerie)" \
        in message
    assert "'agility_cassie/'" in message and "\n" not in message
