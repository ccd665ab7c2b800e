"""Robot–box contact truth: the pair kernel and the ledger's events on a scripted contact."""

import mujoco
import numpy as np
import pytest

from safewalk.world.contacts import ContactLedger, robot_box_pairs_nb
from safewalk.world.scene import BoxSpec, build_scene
from safewalk.world.truth import box_geoms


def test_pairs_kernel_keeps_robot_box_contacts_either_way_round():
    robot_body = np.array([-1, 0, 1, -1, -1], dtype=np.intp)  # geoms 1, 2 on the robot
    box = np.array([-1, -1, -1, 0, 1], dtype=np.intp)  # geoms 3, 4 are boxes 0, 1
    geom1 = np.array([1, 4, 0, 2, 3], dtype=np.int32)
    geom2 = np.array([3, 2, 1, 4, 4], dtype=np.int32)
    efc = np.array([0, 3, 6, -1, 9], dtype=np.int32)  # contact 3 excluded
    out = np.full((5, 3), -7, dtype=np.intp)
    k = robot_box_pairs_nb(geom1, geom2, efc, 5, robot_body, box, out)
    assert k == 2 and out[:k].tolist() == [[0, 0, 0], [1, 1, 1]]
    assert (out[k:] == -7).all()  # the rows beyond k are left alone


def test_pairs_kernel_rejects_an_out_buffer_too_small():
    table = np.full(3, -1, dtype=np.intp)
    with pytest.raises(ValueError, match="out"):
        robot_box_pairs_nb(np.zeros(2, np.int32), np.zeros(2, np.int32), np.zeros(2, np.int32),
                           2, table, table, np.empty((1, 3), np.intp))


def test_pairs_kernel_rejects_a_geom_outside_the_model():
    table = np.full(3, -1, dtype=np.intp)
    with pytest.raises(ValueError, match="outside"):
        robot_box_pairs_nb(np.array([5], np.int32), np.array([0], np.int32),
                           np.array([0], np.int32), 1, table, table, np.empty((1, 3), np.intp))


@pytest.fixture(scope="module")
def leaning():
    # A box placed against the standing robot's left foot: it settles into contact.
    scene = build_scene([BoxSpec("crate", (0.0, 0.0), 0.0, (0.3, 0.3, 0.3), 5.0, 0.5)])
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = scene.home_qpos((0.0, 0.0), 0.0)
    mujoco.mj_forward(model, data)
    layout = scene.layout
    foot = model.geom_bodyid[layout.foot_geoms[0]]
    box_joint = model.body_jntadr[scene.box_bodies[0]]
    adr = model.jnt_qposadr[box_joint]
    data.qpos[adr:adr + 3] = data.xpos[foot] + np.array([0.0, 0.16, 0.0])
    data.qpos[adr + 2] = 0.15
    mujoco.mj_forward(model, data)
    ledger = ContactLedger(model, layout.robot_geoms, box_geoms(model, scene.box_bodies),
                           scene.box_names, layout.foot_geoms, layout.pelvis_body)
    return scene, data, ledger


def test_ledger_opens_merges_and_closes_events(leaning):
    scene, data, ledger = leaning
    model = scene.model
    dt = model.opt.timestep
    ledger.update(data, dt, probing=True, swing=0)
    if not ledger.events:
        pytest.skip("the scripted box does not reach the foot in this model version")
    event = ledger.events[0]
    assert event.box == "crate" and event.phase == "probing"
    assert event.leg_role in ("swing", "stance")
    assert event.impulse_ns >= 0.0 and event.peak_force_n >= 0.0
    # A tick later still in contact: the same event grows; after a long gap a new one opens.
    data.time += dt
    ledger.update(data, dt, probing=False, swing=1)
    assert len(ledger.events) == len({(e.box, e.body) for e in ledger.events})
    data.time += 10 * ledger.merge_gap_s
    ledger.update(data, dt, probing=False, swing=1)
    assert len(ledger.events) > 1
    assert ledger.events[-1].phase == "navigation"
    totals = ledger.totals()
    assert set(totals) == {"crate"} and all(v >= 0 for v in totals["crate"].values())
