"""The H-LIP stepping law with its observers and speed gain: config, law, a short MuJoCo run."""

import dataclasses
import math

import numpy as np
import pytest

from safewalk.biped import LEFT, RIGHT
from safewalk.config import ControllerConfig, DobConfig, HlipConfig
from safewalk.gait.dob import StateDob, VelocityDob
from safewalk.gait.hlip import deadbeat_gain, lip_flow, lqr_gain, p1_orbit, p2_orbit
from safewalk.gait.stepping import CorrectionGate, Preimpact, SteppingLaw
from safewalk.geometry import HeadingFrame
from safewalk.runner import Episode, run_episode
from safewalk.scenario import ScenarioError, load_scenario

# --- config -------------------------------------------------------------------------------------


def test_defaults_are_the_recommended_observer():
    cfg = DobConfig()
    assert (cfg.kind, cfg.hold, cfg.step_input) == ("state", "velocity", "measured")
    assert ControllerConfig().dob == cfg


@pytest.mark.parametrize(("key", "value"), [
    ("kind", "kalman"), ("hold", "position"), ("step_input", "planned"),
    ("order", 0), ("order", 1.5), ("order", True),
    ("cutoff_hz", 0.0), ("cutoff_hz", -0.2), ("cutoff_hz", math.nan), ("cutoff_hz", math.inf),
    ("max_correction", 0.0), ("max_correction", -0.1), ("max_correction", 2.0),
])
def test_bad_value_names_the_key(key, value):
    with pytest.raises(ValueError, match=rf"controller\.dob\.{key} must"):
        DobConfig(**{key: value})


def test_cutoff_must_be_below_the_step_rate_nyquist_frequency():
    # T = 0.35 s: 1/(2T) = 1.43 Hz.
    with pytest.raises(ValueError, match=r"controller\.dob\.cutoff_hz must be below .* 1\.43 Hz"):
        ControllerConfig(dob=DobConfig(cutoff_hz=1.5))
    ControllerConfig(dob=DobConfig(cutoff_hz=1.4))
    # The bound follows the step period, and is not checked while no observer is configured.
    with pytest.raises(ValueError, match=r"0\.833 Hz"):
        ControllerConfig(hlip=dataclasses.replace(ControllerConfig().hlip, t_ssp=0.6),
                         dob=DobConfig(cutoff_hz=1.0))
    ControllerConfig(dob=DobConfig(kind="off", cutoff_hz=1.5))


@pytest.mark.parametrize(("override", "key"), [
    ("controller.dob.cutoff_hz=2.0", "cutoff_hz"),
    ("controller.dob.order=0", "order"),
    ("controller.dob.kind='kalman'", "kind"),
])
def test_scenario_errors_point_at_the_key(override, key):
    with pytest.raises(ScenarioError, match=rf"controller\.dob\.{key}: "):
        load_scenario("flat", [override])


# --- step law -----------------------------------------------------------------------------------


UNBOUNDED = DobConfig(max_correction=1.5)
"""The observers with their correction bounded only by the step limits."""


class FixedCorrection:
    """An observer stand-in that always corrects by the same amount."""

    def __init__(self, value):
        self.value = value
        self.matched_estimate = -value

    def preview(self, x_pre, applied_step):
        return self.value

    def correction(self, x_pre, applied_step):
        return self.value

    def reset(self):
        pass


def make_law(config=None, dob=None):
    return SteppingLaw((config or ControllerConfig()).hlip, dob)


def plain_law(law, x_pre, vel_x, vel_y, swing):
    """The H-LIP law and clamps written out from the orbits (no observer, no speed gain)."""
    hc, model, k = law.config, law.model, law.gain
    x_star, u_star = p1_orbit(model, vel_x)
    x_a, x_b, u_a, u_b = p2_orbit(model, vel_y, hc.step_width)
    # The left swing (right stance) follows x_a with u_a; the right swing x_b with u_b.
    x_lat, u_lat = (x_a, u_a) if swing == LEFT else (x_b, u_b)
    step_x = u_star + k @ (np.array(x_pre[:2]) - x_star)
    step_y = u_lat + k @ (np.array(x_pre[2:]) - x_lat)
    lo, hi = (hc.step_y_min, hc.step_y_max) if swing == LEFT else (-hc.step_y_max, -hc.step_y_min)
    return float(np.clip(step_x, -hc.step_x_max, hc.step_x_max)), float(np.clip(step_y, lo, hi))


CASES = [((0.05, 0.3, 0.12, 0.25), 0.3, 0.0, LEFT), ((0.0, 0.0, -0.13, -0.3), 0.0, 0.1, RIGHT),
         ((0.4, 2.0, 0.5, 1.5), 0.5, 0.2, LEFT), ((-0.1, -0.4, -0.2, -1.0), -0.2, -0.2, RIGHT)]


def plan(law, x_pre, vel_x, vel_y, swing):
    step = law.plan(Preimpact(*x_pre), np.array([vel_x, vel_y]), swing)
    return step.x, step.y


@pytest.mark.parametrize(("x_pre", "vel_x", "vel_y", "swing"), CASES)
def test_without_dob_the_step_law_is_the_plain_hlip_law(x_pre, vel_x, vel_y, swing):
    for law in (make_law(), make_law(dob=DobConfig(kind="off"))):
        assert law.observers is None and law.dob is None
        got = law.plan(Preimpact(*x_pre), np.array([vel_x, vel_y]), swing)
        np.testing.assert_allclose((got.x, got.y), plain_law(law, x_pre, vel_x, vel_y, swing),
                                   atol=1e-12)
        assert got.correction == (0.0, 0.0)
        assert law.dob_estimate is None


def test_the_stepping_gain_is_lqr_by_default():
    law = make_law()
    assert law.config.stepping_gain == "lqr"
    np.testing.assert_array_equal(law.gain, lqr_gain(law.model, q=(1.0, 0.5), r=4.0))


def test_the_deadbeat_stepping_gain_is_used_and_nilpotent():
    law = SteppingLaw(HlipConfig(stepping_gain="deadbeat"))
    np.testing.assert_array_equal(law.gain, deadbeat_gain(law.model))
    closed = law.model.A + np.outer(law.model.B, law.gain)
    np.testing.assert_allclose(np.linalg.eigvals(closed), 0.0, atol=1e-6)
    # Both eigenvalues at zero: (A + B K)² = 0, any pre-impact error is gone after two steps.
    np.testing.assert_allclose(closed @ closed, 0.0, atol=1e-12)
    # The law steps with that gain, not with the LQR one.
    x_pre, vel_x = (0.05, 0.3, 0.12, 0.25), 0.3
    x_star, u_star = p1_orbit(law.model, vel_x)
    deadbeat_step = u_star + deadbeat_gain(law.model) @ (np.array(x_pre[:2]) - x_star)
    assert plan(law, x_pre, vel_x, 0.0, LEFT)[0] == pytest.approx(deadbeat_step, abs=1e-12)
    assert plan(make_law(), x_pre, vel_x, 0.0, LEFT)[0] != pytest.approx(deadbeat_step, abs=1e-3)


def test_a_bad_stepping_gain_names_the_key():
    with pytest.raises(ValueError, match=r"^controller\.hlip\.stepping_gain must be one of "
                                         r"'lqr', 'deadbeat', got 'pid'$"):
        HlipConfig(stepping_gain="pid")
    assert load_scenario("flat", ["controller.hlip.stepping_gain='deadbeat'"]
                         ).controller.hlip.stepping_gain == "deadbeat"
    with pytest.raises(ScenarioError, match=r"controller\.hlip\.stepping_gain: "):
        load_scenario("flat", ["controller.hlip.stepping_gain='pid'"])


def test_only_a_given_observer_config_builds_observers():
    assert make_law().observers is None
    sagittal, lateral = make_law(dob=DobConfig()).observers
    assert isinstance(sagittal, StateDob) and isinstance(lateral, StateDob)
    assert sagittal is not lateral
    paper = make_law(dob=DobConfig(kind="paper"))
    assert all(isinstance(o, VelocityDob) for o in paper.observers)


@pytest.mark.parametrize(("x_pre", "vel_x", "vel_y", "swing"), CASES)
def test_a_fresh_observer_changes_nothing(x_pre, vel_x, vel_y, swing):
    assert plan(make_law(dob=DobConfig()), x_pre, vel_x, vel_y, swing) == plan(
        make_law(), x_pre, vel_x, vel_y, swing)


def test_the_gate_passes_only_the_change_since_the_robot_came_to_a_box():
    gate = CorrectionGate(reach=0.3, ramp_s=0.5, hold_s=1.0)
    far, near = 1.0, 0.2  # pelvis to the nearest box [m]
    gate.update(0.0, far)
    assert gate.apply(np.array([0.02, -0.01])) == (0.0, 0.0)  # closed: d₀ tracks d
    gate.update(0.25, near)  # at the box: w ramps up at 1 / 0.5 s
    assert gate.weight == pytest.approx(0.5)
    assert gate.apply(np.array([0.05, -0.01])) == pytest.approx((0.5 * 0.03, 0.0))
    gate.update(0.75, near)
    assert gate.weight == 1.0
    assert gate.apply(np.array([0.06, 0.01])) == pytest.approx((0.04, 0.02))
    gate.update(1.5, far)  # left the box 0.75 s ago: held open
    assert gate.weight == 1.0
    gate.update(2.0, far)  # 1.25 s ago: ramping out
    assert gate.weight == pytest.approx(0.0, abs=1e-12)
    gate.update(2.5, far)
    assert gate.apply(np.array([0.07, 0.0])) == (0.0, 0.0)
    gate.update(2.75, near)  # a new contact: a new baseline, the last closed value
    assert gate.apply(np.array([0.08, 0.0])) == pytest.approx((0.5 * 0.01, 0.0))
    gate.reset()
    assert gate.weight == 0.0
    with pytest.raises(ValueError, match="reach > 0"):
        CorrectionGate(reach=0.0)


def test_a_gated_law_adds_the_gates_share_of_the_correction():
    gate = CorrectionGate(reach=0.3)
    law = SteppingLaw(ControllerConfig().hlip, UNBOUNDED, gate)
    assert law.gate is gate and SteppingLaw(ControllerConfig().hlip, None, gate).gate is None
    x_pre, vel_x = (0.05, 0.3, 0.12, 0.25), 0.3
    plain = plain_law(law, x_pre, vel_x, 0.0, LEFT)
    law.observers = (FixedCorrection(0.02), FixedCorrection(0.03))
    gate.update(0.0, 1.0)
    assert plan(law, x_pre, vel_x, 0.0, LEFT) == pytest.approx(plain)  # away from the boxes
    law.observers = (FixedCorrection(0.05), FixedCorrection(0.03))
    gate.update(1.0, 0.0)  # at a box for a whole ramp
    step = law.plan(Preimpact(*x_pre), np.array([vel_x, 0.0]), LEFT)
    np.testing.assert_allclose((step.x, step.y), (plain[0] + 0.03, plain[1]), atol=1e-12)
    assert step.correction == pytest.approx((0.03, 0.0))


def test_correction_is_added_before_the_clamps():
    law = make_law(dob=UNBOUNDED)
    hc = law.config
    x_pre, vel_x = (0.05, 0.3, 0.12, 0.25), 0.3
    plain = plain_law(law, x_pre, vel_x, 0.0, LEFT)
    assert hc.step_y_min < plain[1] < hc.step_y_max - 0.03
    law.observers = (FixedCorrection(0.02), FixedCorrection(0.03))
    step = law.plan(Preimpact(*x_pre), np.array([vel_x, 0.0]), LEFT)
    np.testing.assert_allclose((step.x, step.y), (plain[0] + 0.02, plain[1] + 0.03), atol=1e-12)
    assert step.correction == (0.02, 0.03)
    # Large corrections saturate at the step limits, whichever way they point.
    law.observers = (FixedCorrection(5.0), FixedCorrection(-5.0))
    assert plan(law, x_pre, vel_x, 0.0, LEFT) == (hc.step_x_max, hc.step_y_min)
    assert plan(law, x_pre, vel_x, 0.0, RIGHT)[1] == -hc.step_y_max
    law.observers = (FixedCorrection(-5.0), FixedCorrection(5.0))
    assert plan(law, x_pre, vel_x, 0.0, RIGHT) == (-hc.step_x_max, -hc.step_y_min)


def test_each_plane_s_correction_is_bounded_before_it_is_added():
    law = make_law(dob=DobConfig(max_correction=0.02))
    x_pre, vel_x = (0.05, 0.3, 0.12, 0.25), 0.3
    plain = plain_law(law, x_pre, vel_x, 0.0, LEFT)
    law.observers = (FixedCorrection(0.05), FixedCorrection(-0.01))
    step = law.plan(Preimpact(*x_pre), np.array([vel_x, 0.0]), LEFT)
    np.testing.assert_allclose((step.x, step.y), (plain[0] + 0.02, plain[1] - 0.01), atol=1e-12)
    assert step.correction == pytest.approx((0.02, -0.01))
    law.observers = (FixedCorrection(-0.3), FixedCorrection(0.3))
    assert law.plan(Preimpact(*x_pre), np.array([vel_x, 0.0]), LEFT).correction == \
        pytest.approx((-0.02, 0.02))


def test_preimpact_is_the_lip_flow_to_the_end_of_the_step():
    law = make_law()
    frame = HeadingFrame.from_yaw(0.4)
    com, vel, pivot = np.array([0.3, 0.2, 0.85]), np.array([0.4, -0.1, 0.0]), np.array([0.1, 0.3])
    p_x, p_y = frame.local(*(com[:2] - pivot))
    v_x, v_y = frame.local(*vel[:2])
    for step_time in (0.0, 0.2, law.model.t_ssp, 0.5):
        got = law.preimpact(frame, com, vel, pivot, step_time)
        left = max(law.model.t_ssp - step_time, 0.0)
        np.testing.assert_allclose(got[0:2], lip_flow(p_x, v_x, left, law.model.lam), atol=1e-12)
        np.testing.assert_allclose(got[2:4], lip_flow(p_y, v_y, left, law.model.lam), atol=1e-12)


def test_speed_gain_adapts_toward_the_commanded_speed_and_stays_clamped():
    law = make_law()
    frame = HeadingFrame.from_yaw(0.0)
    x_pre = Preimpact(0.0, 0.0, 0.0, 0.0)
    hc = law.config
    # Steps of 0.35 s that realise half the commanded 0.4 m/s: the gain grows by r·0.5 a step.
    t, com = 0.0, np.zeros(2)
    law.start_step(t, com.copy())
    gains = []
    for _ in range(6):
        t += 0.35
        com = com + np.array([0.2 * 0.35, 0.0])
        law.touchdown(t, frame, x_pre, np.array([0.07, 0.27]), com.copy(), np.array([0.4, 0.0]))
        law.start_step(t, com.copy())
        gains.append(float(law.speed_gain[0]))
    np.testing.assert_allclose(gains[:2], [hc.speed_gain_rate * 0.5, 2 * hc.speed_gain_rate * 0.5])
    assert gains[-1] == hc.speed_gain_max
    assert law.speed_gain[1] == 0.0  # lateral rate 0 by default, command 0


# --- closed loop --------------------------------------------------------------------------------


class Recorder:
    """Wraps an observer and records its touchdown updates."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    @property
    def matched_estimate(self):
        return self.inner.matched_estimate

    def correction(self, x_pre, applied_step):
        self.calls.append((tuple(x_pre), applied_step))
        return self.inner.correction(x_pre, applied_step)

    def preview(self, x_pre, applied_step):
        return self.inner.preview(x_pre, applied_step)

    def reset(self):
        self.inner.reset()


def test_cbf_dob_walks_and_logs_the_observer(tmp_path):
    # No obstacles: cbf-dob is the baseline with the DOB.
    scenario = load_scenario("flat", ["duration_s=3.0"])
    summary = run_episode(scenario, method="cbf-dob", out_dir=tmp_path)
    assert summary["status"] == "timeout" and summary["n_steps"] >= 5
    info = summary["dob"]
    assert info["kind"] == "state" and info["order"] == 2 and info["step_input"] == "measured"
    for key in ("max_abs_correction_m", "max_abs_estimate_m"):
        assert set(info[key]) == {"sagittal", "lateral"}
        assert all(0.0 < v < 0.2 for v in info[key].values())
    log = np.load(tmp_path / "log.npz")
    assert log["dob_correction"].shape == (len(log["t"]), 2)
    assert np.all(np.isfinite(log["dob_correction"])) and np.all(np.isfinite(log["dob_estimate"]))
    assert np.abs(log["dob_correction"]).max() <= max(info["max_abs_correction_m"].values())


@pytest.mark.parametrize("step_input", ["measured", "commanded"])
def test_observers_get_each_touchdown_with_the_previous_step(step_input, monkeypatch):
    scenario = load_scenario("flat", ["duration_s=2.5",
                                      f"controller.dob.step_input='{step_input}'"])
    episode = Episode(scenario, method="cbf-dob")
    law = episode.controller.stepping
    law.observers = tuple(Recorder(o) for o in law.observers)
    realised, commanded, last_plan = [], [], [None]
    plan_step, touchdown = law.plan, law.touchdown

    def recording_plan(*args):
        last_plan[0] = plan_step(*args)
        return last_plan[0]

    def recording_touchdown(t, frame, x_pre, realised_step, com_xy, command):
        # The last command of the ending swing, and the step realised by its landing.
        commanded.append((last_plan[0].x, last_plan[0].y))
        realised.append(np.array(realised_step))
        touchdown(t, frame, x_pre, realised_step, com_xy, command)

    monkeypatch.setattr(law, "plan", recording_plan)
    monkeypatch.setattr(law, "touchdown", recording_touchdown)
    summary = episode.run()
    assert summary["dob"]["step_input"] == step_input
    steps = realised if step_input == "measured" else commanded
    assert not np.allclose(realised, commanded, atol=1e-3)  # the two inputs differ
    for plane, recorder in enumerate(law.observers):
        assert len(recorder.calls) == len(steps) >= 4
        applied = [step for _, step in recorder.calls]
        # Touchdown k pairs the state x_k with the step u_{k−1} of the touchdown before.
        np.testing.assert_array_equal(applied[1:], [r[plane] for r in steps[:-1]])
        assert applied[0] == 0.0


def test_without_dob_the_summary_and_log_say_so():
    episode = Episode(load_scenario("flat", ["duration_s=0.2"]), method="cbf")
    summary = episode.run()
    assert summary["dob"] is None
    assert np.all(np.isnan(episode.log["dob_correction"]))


def test_only_cbf_dob_with_a_contact_reach_and_the_box_contact_stage_gates_its_observers():
    gated = load_scenario("paper", ["controller.dob.contact_reach=0.3"])
    assert isinstance(Episode(gated, "cbf-dob").controller.stepping.gate, CorrectionGate)
    assert Episode(gated, "cbf").controller.stepping.gate is None  # no observers
    assert Episode(load_scenario("paper"), "cbf-dob").controller.stepping.gate is None  # default
    no_stage = load_scenario("paper", ["controller.dob.contact_reach=0.3",
                                       "controller.footholds.enabled=false"])
    assert Episode(no_stage, "cbf-dob").controller.stepping.gate is None
