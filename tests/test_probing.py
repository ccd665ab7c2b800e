"""A probing run in MuJoCo: the robot pokes both boxes and learns which is heavier."""

import contextlib
import functools
import json

import mujoco
import pytest

from safewalk.analysis.estimation import estimate_masses, write_estimation
from safewalk.cli import main
from safewalk.control.walking import WalkingController
from safewalk.runner import Episode
from safewalk.scenario import load_scenario
from scenario_files import one_box

# MuJoCo's ground truth that only metrics and tests may read: the contact list and forces,
# constraint and external forces, and the model's masses and inertias (the boxes' among them).
DATA_TRUTH = ("contact", "efc_force", "cfrc_ext", "cfrc_int", "qfrc_constraint")
MODEL_TRUTH = ("body_mass", "body_inertia", "body_subtreemass")
FUNCTION_TRUTH = ("mj_contactForce",)


@contextlib.contextmanager
def ground_truth_raises():
    """Make every ground-truth accessor raise, and restore them after."""
    def trip(name, *_args, **_kwargs):
        raise AssertionError(f"the controller read MuJoCo's {name} during a control tick")

    saved = [(mujoco.MjData, n, mujoco.MjData.__dict__[n]) for n in DATA_TRUTH]
    saved += [(mujoco.MjModel, n, mujoco.MjModel.__dict__[n]) for n in MODEL_TRUTH]
    saved += [(mujoco, n, getattr(mujoco, n)) for n in FUNCTION_TRUTH]
    try:
        for owner, name, _ in saved:
            raiser = functools.partial(trip, name)
            setattr(owner, name, property(raiser) if owner is not mujoco else raiser)
        yield
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


@pytest.fixture(scope="module")
def probed():
    # 20 s covers the walk to both standoffs, the two pokes (which push the boxes), the
    # settling steps and the walk back to the start. Every control tick runs with MuJoCo's
    # ground truth made to raise; the runner's metrics, between ticks, still read it.
    tick = WalkingController.tick

    def tripwired_tick(self, data):
        with ground_truth_raises():
            tick(self, data)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(WalkingController, "tick", tripwired_tick)
        return estimate_masses(load_scenario("paper", ["duration_s=20"]))


def test_the_tripwire_trips():
    # Not vacuous: reading any of the accessors inside it raises.
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    data = mujoco.MjData(model)
    for name in DATA_TRUTH:
        with ground_truth_raises(), pytest.raises(AssertionError, match=name):
            getattr(data, name)
    for name in MODEL_TRUTH:
        with ground_truth_raises(), pytest.raises(AssertionError, match=name):
            getattr(model, name)
    with ground_truth_raises(), pytest.raises(AssertionError, match="mj_contactForce"):
        mujoco.mj_contactForce(model, data, 0, None)
    assert data.efc_force.shape == (0,)  # restored


def test_probing_learns_the_order_without_falling(probed):
    summary = probed["summary"]
    assert summary["probe_done_time_s"] is not None
    assert not summary["fell"]
    assert probed["priority"] == ["heavy", "light"]
    heavy = summary["mass_estimates_kg"]["heavy"]
    light = summary["mass_estimates_kg"]["light"]
    assert heavy is not None and light is not None and heavy > 1.5 * light
    for name, truth in summary["true_masses_kg"].items():
        assert summary["mass_estimates_kg"][name] == pytest.approx(truth, rel=0.3), name


def test_force_estimate_beats_the_paper_blend(probed):
    quality = probed["force_estimate"]
    assert quality["n_samples"] > 100
    assert quality["inverse_dynamics"]["mae_n"] < quality["paper_blend"]["mae_n"]


def test_estimation_outputs_are_written(probed, tmp_path):
    write_estimation(probed, tmp_path)
    data = json.loads((tmp_path / "estimation.json").read_text())
    assert set(data["boxes"]) == {"heavy", "light"}
    assert (tmp_path / "fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimate_command_rejects_a_scenario_without_boxes(capsys):
    assert main(["estimate", "flat"]) == 2
    assert "no obstacles" in capsys.readouterr().err


def test_contact_truth_names_the_kicking_feet(probed):
    # Ground truth: each box is touched while probing, by the kicking swing foot, and the
    # impulse it records is that of a kick (a few N·s), not a graze.
    summary = probed["summary"]
    probing = [e for e in summary["contacts"] if e["phase"] == "probing"]
    for box in ("heavy", "light"):
        kicks = [e for e in probing if e["box"] == box and e["leg_role"] == "swing"
                 and e["body"].endswith("foot")]
        assert kicks, box
        assert max(e["impulse_ns"] for e in kicks) > 1.0
        assert all(e["end_s"] >= e["start_s"] for e in kicks)
    totals = summary["contact_impulse_ns"]
    assert sum(totals["heavy"].values()) > 1.0 and sum(totals["light"].values()) > 1.0


# A box no kick slides (29 kg at μ 0.47: 134 N), the first box of a stress draw that fell with
# the old 0.12 m standoff: its braking steps and the later swings struck the face it stood at.
UNMOVABLE = one_box(11.0, (3.2, 0.0), (0.97, 0.42), mass_kg=29.0, friction=0.47)


def test_probing_a_box_it_cannot_slide_touches_it_only_with_the_kick(tmp_path):
    # Ground truth: while probing, the box is touched by the kicking foot's poke alone (a
    # rebound of the same swing counts), never by a braking step, a later swing or a shin.
    path = tmp_path / "unmovable.toml"
    path.write_text(UNMOVABLE)
    summary = Episode(load_scenario(str(path)), method="cbf").run()
    assert not summary["fell"]
    probing = [e for e in summary["contacts"] if e["phase"] == "probing"]
    assert probing and all(e["body"].endswith("foot") for e in probing)
    assert probing[-1]["start_s"] - probing[0]["start_s"] < 1.0  # one kick, no later strikes
    assert sum(e["impulse_ns"] for e in probing) < 15.0
