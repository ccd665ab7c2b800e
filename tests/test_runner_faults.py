"""Faults injected at run time: each ends or degrades the episode with a named status, a
summary entry and one log line, and never escapes as an exception."""

import json
import logging

import daqp
import numpy as np
import pytest

import safewalk.estimation.interaction as interaction_module
import safewalk.wbc.whole_body as whole_body_module
from safewalk.behaviour.navigation import Navigator
from safewalk.behaviour.probe import ProbePlanner
from safewalk.cli import main
from safewalk.faults import FAULT_LAYERS
from safewalk.gait.stepping import SteppingLaw, StepPlan
from safewalk.runner import Episode
from safewalk.safety.planner import SafetyPlanner
from safewalk.scenario import load_scenario
from safewalk.world.perception import BoxObserver
from scenario_files import one_box

FAULT_TIME = 1.0  # sim time at which a fault is injected [s]; walking has begun by then


def flat(duration=1.6):
    return load_scenario("flat", [f"duration_s={duration}"])


def paper(duration=1.6):
    return load_scenario("paper", [f"duration_s={duration}"])


def run_logged(caplog, episode):
    """Run an episode; return its summary and the runner's warning lines."""
    with caplog.at_level(logging.WARNING, logger="safewalk"):
        summary = episode.run()
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("safewalk")]
    return summary, lines


def assert_fault(summary, lines, layer):
    assert summary["status"] == "diverged"
    assert summary["fault"]["layer"] == layer
    assert summary["fault"]["time_s"] == pytest.approx(FAULT_TIME, abs=0.05)
    assert summary["status_detail"].startswith("diverged at ")
    assert f"in {layer}: " in summary["status_detail"]
    assert lines.count(summary["status_detail"]) == 1  # logged once
    json.dumps(summary, allow_nan=False)  # still a writable summary


def later(value_of, bad):
    """Wrap a method so that it returns ``bad(result)`` once the sim passes FAULT_TIME."""

    def wrapper(self, *args, **kwargs):
        result = value_of(self, *args, **kwargs)
        return bad(result) if wrapper.now[0] >= FAULT_TIME else result

    wrapper.now = [0.0]
    return wrapper


def clock(episode, *wrappers):
    """Feed the episode's sim time to the wrappers through the on_step hook."""

    def hook(data):
        for w in wrappers:
            w.now[0] = data.time

    episode.on_step = hook


@pytest.fixture
def probing_done(monkeypatch):
    """Skip probing: the safety planner drives the robot from the first step."""
    monkeypatch.setattr(ProbePlanner, "done", property(lambda self: True))


def test_fault_layers_are_the_documented_ones():
    assert FAULT_LAYERS == ("physics", "perception", "navigation", "safety", "gait", "wbc")


def nan_step(plan):
    return StepPlan(float("nan"), plan.y, plan.correction)


def test_nan_step_length_is_a_gait_fault(monkeypatch, caplog):
    wrapper = later(SteppingLaw.plan, nan_step)
    monkeypatch.setattr(SteppingLaw, "plan", wrapper)
    episode = Episode(flat())
    clock(episode, wrapper)
    assert_fault(*run_logged(caplog, episode), "gait")


def test_nan_desired_velocity_is_a_navigation_fault(monkeypatch, caplog):
    wrapper = later(Navigator.limit, lambda r: np.full_like(r, np.nan))
    monkeypatch.setattr(Navigator, "limit", wrapper)
    episode = Episode(flat())
    clock(episode, wrapper)
    assert_fault(*run_logged(caplog, episode), "navigation")


def test_nan_ik_is_a_wbc_fault(monkeypatch, caplog):
    solve = whole_body_module.wbc_solve_nb
    now = [0.0]

    def bad_solve(*args):
        dq, qdot, rank, tau_ff = solve(*args)
        if now[0] >= FAULT_TIME:
            tau_ff = np.full_like(tau_ff, np.nan)
        return dq, qdot, rank, tau_ff

    bad_solve.now = now
    monkeypatch.setattr(whole_body_module, "wbc_solve_nb", bad_solve)
    episode = Episode(flat())
    clock(episode, bad_solve)
    assert_fault(*run_logged(caplog, episode), "wbc")


def test_nan_box_pose_is_a_perception_fault(monkeypatch, caplog):
    def nan_pose(observation):
        return observation._replace(position=np.full_like(observation.position, np.nan))

    wrapper = later(BoxObserver.observe, nan_pose)
    monkeypatch.setattr(BoxObserver, "observe", wrapper)
    episode = Episode(paper(), method="cbf")
    clock(episode, wrapper)
    assert_fault(*run_logged(caplog, episode), "perception")


def test_nan_planner_command_is_a_safety_fault(monkeypatch, caplog, probing_done):
    def nan_command(step):
        step.command[:] = np.nan
        return step

    wrapper = later(SafetyPlanner.step, nan_command)
    monkeypatch.setattr(SafetyPlanner, "step", wrapper)
    episode = Episode(paper(), method="cbf")
    clock(episode, wrapper)
    assert_fault(*run_logged(caplog, episode), "safety")


def test_nan_state_is_a_physics_fault(caplog):
    episode = Episode(flat())

    def hook(data):
        if data.time >= FAULT_TIME:
            data.qvel[3] = np.nan

    episode.on_step = hook
    summary, lines = run_logged(caplog, episode)
    assert_fault(summary, lines, "physics")


def test_exploding_state_is_divergence_not_a_fall(caplog):
    episode = Episode(flat())

    def hook(data):
        if data.time >= FAULT_TIME:
            data.qvel[7] = 1e3  # a joint spun up far beyond anything physical

    episode.on_step = hook
    summary, lines = run_logged(caplog, episode)
    assert_fault(summary, lines, "physics")
    assert "generalised velocity" in summary["fault"]["message"]


def test_fall_is_named_with_its_reason(caplog):
    # A 400 N sideways shove for 0.3 s knocks the robot over.
    scenario = load_scenario("flat", ["duration_s=4", "pushes=[{start_s=1.0, duration_s=0.3, "
                                      "force_n=[0.0,400.0,0.0]}]"])
    summary, lines = run_logged(caplog, Episode(scenario))
    assert summary["status"] == "fell" and summary["fell"] and summary["fault"] is None
    assert summary["status_detail"].startswith("fell at ")
    assert ("pelvis height" in summary["status_detail"]
            or "touched the floor" in summary["status_detail"])
    assert lines.count(summary["status_detail"]) == 1


def test_unsolvable_qp_degrades_to_the_brake(monkeypatch, caplog, probing_done):
    solve = daqp.solve

    def failing(*args):
        x, fval, _, info = solve(*args)
        return x, fval, -4, info  # "iteration limit": the filter must not trust x

    monkeypatch.setattr(daqp, "solve", failing)
    # Without probing the planner reaches the boxes (and needs QPs) by about 5 s.
    summary, lines = run_logged(caplog, Episode(paper(8.0), method="cbf"))
    assert summary["status"] in ("timeout", "reached") and summary["fault"] is None
    counts = summary["filter_status_counts"]
    assert counts.get("fallback", 0) > 0
    warning = [w for w in summary["warnings"] if w.startswith("safety filter: brake fallback")]
    assert len(warning) == 1 and f"on {counts['fallback']} of " in warning[0]
    assert warning[0] in lines


ONE_BOX = one_box(8.0, (2.0, 0.0), (0.8, 0.25), mass_kg=5.0, friction=0.5)


def test_estimator_without_usable_samples_degrades(monkeypatch, caplog, tmp_path):
    # Every force estimate is NaN: each sample is dropped, so the probed box ends with no
    # samples and an unknown mass, and the run goes on (probing the box takes ~7 s).
    nan_force = lambda *args, **kwargs: np.full(3, np.nan)  # noqa: E731
    monkeypatch.setattr(interaction_module, "contact_force_from_residual", nan_force)
    path = tmp_path / "one_box.toml"
    path.write_text(ONE_BOX)
    summary, lines = run_logged(caplog, Episode(load_scenario(str(path)), method="cbf"))
    assert summary["fault"] is None and summary["status"] == "timeout"
    dropped = [w for w in summary["warnings"] if "non-finite force samples dropped" in w]
    assert len(dropped) == 1 and dropped[0] in lines
    assert int(dropped[0].split()[1]) > 0
    assert summary["mass_estimates_kg"] == {"box": None}
    assert summary["priority"] == ["box"]
    missing = [w for w in summary["warnings"] if "no contact samples for box 'box'" in w]
    assert len(missing) == 1 and missing[0] in lines


def test_cli_reports_a_fault_without_a_traceback(monkeypatch, capsys, tmp_path):
    wrapper = later(SteppingLaw.plan, nan_step)
    monkeypatch.setattr(SteppingLaw, "plan", wrapper)
    original_init = Episode.__init__

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        clock(self, wrapper)

    monkeypatch.setattr(Episode, "__init__", init)
    code = main(["run", "flat", "--set", "duration_s=1.6", "--out", str(tmp_path), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0  # the run ended with a result: a status, not an error
    assert "status: diverged" in out and "in gait: non-finite step lengths" in out
    assert "Traceback" not in err
    assert any(line.startswith("safewalk: warning: diverged at ") for line in err.splitlines())
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["fault"]["layer"] == "gait"
