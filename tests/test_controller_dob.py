"""The disturbance observer in the walking controller: config, step law, a short MuJoCo run."""

import dataclasses
import math

import numpy as np
import pytest

from safewalk.config import ControllerConfig, DobConfig
from safewalk.controller import LEFT, RIGHT, WalkingController
from safewalk.gait.dob import StateDob, VelocityDob
from safewalk.runner import Episode, run_episode
from safewalk.scenario import ScenarioError, load_scenario
from safewalk.world.scene import build_scene

# --- config -------------------------------------------------------------------------------------


def test_defaults_are_the_recommended_observer():
    cfg = DobConfig()
    assert (cfg.kind, cfg.hold, cfg.step_input) == ("state", "velocity", "measured")
    assert ControllerConfig().dob == cfg


@pytest.mark.parametrize(("key", "value"), [
    ("kind", "kalman"), ("hold", "position"), ("step_input", "planned"),
    ("order", 0), ("order", 1.5), ("order", True),
    ("cutoff_hz", 0.0), ("cutoff_hz", -0.2), ("cutoff_hz", math.nan), ("cutoff_hz", math.inf),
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


@pytest.fixture(scope="module")
def scene():
    return build_scene()


def make_controller(scene, config=None, dob_on=False):
    return WalkingController(scene, config or ControllerConfig(), np.array([3.0, 0.0]),
                             dob=dob_on)


def plain_law(ctrl, x_pre, vel_x, vel_y, swing):
    """The H-LIP law and clamps written out from the model (no observer)."""
    hc, model, k = ctrl.config.hlip, ctrl.hlip, ctrl.gain
    x_star = vel_x * ctrl._p1_unit
    side = 0 if swing == LEFT else 1
    x_lat = vel_y * ctrl._p2_velocity[side] + hc.step_width * ctrl._p2_width[side]
    u_lat = vel_y * model.step_period + (hc.step_width if swing == LEFT else -hc.step_width)
    step_x = vel_x * model.step_period + k @ (np.array(x_pre[:2]) - x_star)
    step_y = u_lat + k @ (np.array(x_pre[2:]) - x_lat)
    lo, hi = (hc.step_y_min, hc.step_y_max) if swing == LEFT else (-hc.step_y_max, -hc.step_y_min)
    return float(np.clip(step_x, -hc.step_x_max, hc.step_x_max)), float(np.clip(step_y, lo, hi))


CASES = [((0.05, 0.3, 0.12, 0.25), 0.3, 0.0, LEFT), ((0.0, 0.0, -0.13, -0.3), 0.0, 0.1, RIGHT),
         ((0.4, 2.0, 0.5, 1.5), 0.5, 0.2, LEFT), ((-0.1, -0.4, -0.2, -1.0), -0.2, -0.2, RIGHT)]


@pytest.mark.parametrize(("x_pre", "vel_x", "vel_y", "swing"), CASES)
def test_without_dob_the_step_law_is_the_plain_hlip_law(scene, x_pre, vel_x, vel_y, swing):
    for ctrl in (make_controller(scene),
                 make_controller(scene, ControllerConfig(dob=DobConfig(kind="off")), True)):
        assert ctrl.observers is None
        got = ctrl._step_lengths(x_pre, vel_x, vel_y, swing)
        np.testing.assert_allclose(got, plain_law(ctrl, x_pre, vel_x, vel_y, swing), atol=1e-12)
        assert np.all(ctrl.dob_correction == 0.0)


def test_only_the_dob_method_builds_observers(scene):
    assert make_controller(scene).observers is None  # kind "state" by default, but not asked
    sagittal, lateral = make_controller(scene, dob_on=True).observers
    assert isinstance(sagittal, StateDob) and isinstance(lateral, StateDob)
    assert sagittal is not lateral
    paper = make_controller(scene, ControllerConfig(dob=DobConfig(kind="paper")), True)
    assert all(isinstance(o, VelocityDob) for o in paper.observers)


@pytest.mark.parametrize(("x_pre", "vel_x", "vel_y", "swing"), CASES)
def test_a_fresh_observer_changes_nothing(scene, x_pre, vel_x, vel_y, swing):
    ctrl = make_controller(scene, dob_on=True)
    plain = make_controller(scene)
    assert ctrl._step_lengths(x_pre, vel_x, vel_y, swing) == plain._step_lengths(
        x_pre, vel_x, vel_y, swing)


def test_correction_is_added_before_the_clamps(scene):
    ctrl = make_controller(scene, dob_on=True)
    hc = ctrl.config.hlip
    x_pre, vel_x = (0.05, 0.3, 0.12, 0.25), 0.3
    plain = plain_law(ctrl, x_pre, vel_x, 0.0, LEFT)
    assert hc.step_y_min < plain[1] < hc.step_y_max - 0.03
    ctrl.observers = (FixedCorrection(0.02), FixedCorrection(0.03))
    np.testing.assert_allclose(ctrl._step_lengths(x_pre, vel_x, 0.0, LEFT),
                               (plain[0] + 0.02, plain[1] + 0.03), atol=1e-12)
    np.testing.assert_array_equal(ctrl.dob_correction, (0.02, 0.03))
    # Large corrections saturate at the step limits, whichever way they point.
    ctrl.observers = (FixedCorrection(5.0), FixedCorrection(-5.0))
    assert ctrl._step_lengths(x_pre, vel_x, 0.0, LEFT) == (hc.step_x_max, hc.step_y_min)
    assert ctrl._step_lengths(x_pre, vel_x, 0.0, RIGHT)[1] == -hc.step_y_max
    ctrl.observers = (FixedCorrection(-5.0), FixedCorrection(5.0))
    assert ctrl._step_lengths(x_pre, vel_x, 0.0, RIGHT) == (-hc.step_x_max, -hc.step_y_min)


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
def test_observers_get_each_touchdown_with_the_previous_step(step_input):
    scenario = load_scenario("flat", ["duration_s=2.5",
                                      f"controller.dob.step_input='{step_input}'"])
    episode = Episode(scenario, method="cbf-dob")
    ctrl = episode.controller
    ctrl.observers = tuple(Recorder(o) for o in ctrl.observers)
    realised, commanded = [], []
    switch = ctrl._switch_stance

    def record(data, com_vel):
        commanded.append(ctrl._step_command.copy())  # the last command of the ending swing
        switch(data, com_vel)
        realised.append(ctrl.gait.last_step.copy())

    ctrl._switch_stance = record
    summary = episode.run()
    assert summary["dob"]["step_input"] == step_input
    steps = realised if step_input == "measured" else commanded
    assert not np.allclose(realised, commanded, atol=1e-3)  # the two inputs differ
    for plane, recorder in enumerate(ctrl.observers):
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
