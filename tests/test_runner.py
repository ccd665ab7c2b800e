"""Closed-loop runs in MuJoCo: short, but they fail if the robot falls."""

import json
import time

import numpy as np
import pytest

from safewalk.runner import Episode, run_episode
from safewalk.scenario import load_scenario

SUMMARY_KEYS = {
    "scenario", "method", "seed", "status", "reached_goal", "fell", "goal_error_m",
    "time_to_goal_s", "sim_time_s", "wall_time_s", "real_time_factor", "max_step_length_x_m",
    "yaw_error_max_rad", "yaw_error_rms_rad", "min_h", "priority", "mass_estimates_kg",
    "true_masses_kg", "obstacle_displacement_m", "saturation_fraction", "versions",
}


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    out = tmp_path_factory.mktemp("flat")
    scenario = load_scenario("flat", ["duration_s=4.0"])
    summary = run_episode(scenario, out_dir=out)
    return summary, out


def test_short_walk_does_not_fall_and_moves_toward_goal(short_walk):
    summary, out = short_walk
    assert summary["status"] == "timeout"  # 4 s is too short to reach [3.2, 0]
    assert not summary["fell"]
    log = np.load(out / "log.npz")
    pelvis = log["pelvis"]
    assert pelvis[:, 2].min() > 0.8  # stays upright, no crouch or hop
    assert pelvis[-1, 0] > 0.15  # walked forward
    assert abs(pelvis[-1, 1]) < 0.15
    assert summary["n_steps"] >= 8
    assert summary["saturation_fraction"] < 0.05


def test_summary_has_contract_fields(short_walk):
    summary, out = short_walk
    on_disk = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(on_disk)
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["versions"]["mujoco"]


def test_fall_is_detected_and_ends_the_run():
    # A 600 N sideways shove for 0.3 s knocks the robot over: the run must end as "fell".
    scenario = load_scenario("flat", [
        "duration_s=6.0",
        "pushes=[{start_s=1.5, duration_s=0.3, force_n=[0.0, 600.0, 0.0]}]",
    ])
    summary = Episode(scenario).run()
    assert summary["status"] == "fell"
    assert summary["fell"] and not summary["reached_goal"]
    assert summary["sim_time_s"] < 6.0


def test_unknown_method_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown method"):
        Episode(load_scenario("flat"), method="teleport")


def test_stop_after_goal_ends_the_episode_early():
    scenario = load_scenario("flat", ["goal=[0.05,0.0]", "stop_after_goal_s=0.2",
                                      "duration_s=5.0"])
    summary = Episode(scenario).run()
    assert summary["status"] == "reached"
    assert summary["sim_time_s"] == pytest.approx(0.2, abs=0.01)


class SlowRecorder:
    """A stand-in for VideoRecorder whose frames and file take known wall time, no OpenGL."""

    FRAME_S = 0.03
    WRITE_S = 0.1

    frames = 0  # captured by the last instance

    def __init__(self, model):
        self.calls = 0
        SlowRecorder.frames = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def maybe_capture(self, data):
        self.calls += 1
        if self.calls % 20 == 1:  # a "frame" every 20 calls (one per control tick)
            time.sleep(self.FRAME_S)
            SlowRecorder.frames += 1
            return True
        return False

    def write(self, path):
        time.sleep(self.WRITE_S)
        path.write_bytes(b"")
        return path


def test_video_rendering_is_timed_apart_from_the_simulation(tmp_path):
    scenario = load_scenario("flat", ["duration_s=0.2"])  # 200 control ticks of 1 ms
    start = time.perf_counter()
    summary = run_episode(scenario, out_dir=tmp_path, video=SlowRecorder)
    elapsed = time.perf_counter() - start
    assert SlowRecorder.frames >= 5
    rendering = SlowRecorder.frames * SlowRecorder.FRAME_S + SlowRecorder.WRITE_S
    assert summary["render_time_s"] >= rendering
    # The simulation's wall time and real-time factor leave the rendering out.
    assert summary["wall_time_s"] <= elapsed - rendering
    assert summary["real_time_factor"] == pytest.approx(
        summary["sim_time_s"] / summary["wall_time_s"])
    assert json.loads((tmp_path / "summary.json").read_text()) == json.loads(json.dumps(summary))


def test_no_video_no_render_time(short_walk):
    summary, _ = short_walk
    assert "render_time_s" not in summary
