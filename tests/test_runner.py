"""Closed-loop runs in MuJoCo: short, but they fail if the robot falls."""

import json
import time

import numpy as np
import pytest

from safewalk.runner import Episode, run_episode
from safewalk.runner.episode import (
    CHECK_FLOOR,
    CHECK_LOW,
    CHECK_NON_FINITE,
    CHECK_OK,
    CHECK_SPEED,
    CHECK_WARNING,
    state_check_nb,
)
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


def _state_check_reference(qpos, qvel, warnings, bad, max_speed, fall_height, geom1, geom2,
                           floor, watched):
    """The checks of `state_check_nb` in plain numpy, in the same order."""
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        return CHECK_NON_FINITE, -1
    if np.abs(qvel).max(initial=0.0) > max_speed:
        return CHECK_SPEED, -1
    hits = np.flatnonzero(warnings[bad] > 0)
    if hits.size:
        return CHECK_WARNING, int(hits[0])
    if qpos[2] < fall_height:
        return CHECK_LOW, -1
    for g1, g2 in zip(geom1, geom2, strict=True):
        other = g2 if g1 == floor else g1 if g2 == floor else None
        if other is not None and watched[other]:
            return CHECK_FLOOR, int(other)
    return CHECK_OK, -1


@pytest.mark.parametrize("case", range(200))
def test_state_check_kernel_matches_the_reference(case):
    rng = np.random.default_rng(case)
    qpos = rng.normal(0.0, 1.0, 9)
    qpos[2] = rng.uniform(0.4, 1.0)
    qvel = rng.normal(0.0, 30.0, 8)
    if case % 7 == 0:
        (qpos if case % 2 else qvel)[rng.integers(8)] = rng.choice([np.nan, np.inf, -np.inf])
    # MuJoCo's warning counts are a strided int32 view: the kernel takes any layout.
    warnings = np.zeros((8, 2), np.int32)[:, 0]
    if case % 5 == 0:
        warnings[rng.integers(8)] = 1
    bad = np.array([1, 2, 3, 5], np.int64)
    ncon = int(rng.integers(0, 6))
    pairs = rng.integers(0, 6, (ncon, 2)).astype(np.int32)
    watched = rng.random(6) < 0.4
    geom1, geom2 = pairs[:, 0].copy(), pairs[:, 1].copy()
    got = state_check_nb(qpos, qvel, warnings, bad, 60.0, 0.55, geom1, geom2, ncon, 0, watched)
    assert got == _state_check_reference(qpos, qvel, warnings, bad, 60.0, 0.55, geom1, geom2, 0,
                                         watched)
