import dataclasses
import json
import math
import random
import shutil
import signal
import subprocess
import sys
import time

import pytest
from scipy.stats import binomtest

from safewalk.cli import main
from safewalk.scenario import Randomization, ScenarioError, load_scenario, load_sweep_scenario
from safewalk.sweep import (
    EPISODES_FILE,
    SWEEP_FILE,
    WALL_TIME_FIELDS,
    SweepError,
    draw_episode,
    episode_seed,
    read_records,
    run_sweep,
    summarize,
    wilson_interval,
)

# The integration tests share one small sweep: 3 episodes of 0.3 s of the paper scenario.
SETS = ["duration_s=0.3"]
N, SEED = 3, 7


def comparable(out_dir):
    records = read_records(out_dir / EPISODES_FILE)
    return sorted(({k: v for k, v in r.items() if k not in WALL_TIME_FIELDS} for r in records),
                  key=lambda r: (r["episode"], r["method"]))


def sweep(out_dir, **kwargs):
    base, spec = load_sweep_scenario("paper", SETS)
    options = {"n": N, "methods": ["baseline"], "seed": SEED, "workers": 1} | kwargs
    return run_sweep(base, spec, out_dir=out_dir, **options)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    result = sweep(out)
    assert (result.total, result.done, result.ran, result.interrupted) == (N, N, N, False)
    return out


def one_error_line(capsys, code, argv):
    assert main(argv) == code
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("safewalk: error: "), lines
    return lines[0]


# --------------------------------------------------------------------------------------------
# Draws
# --------------------------------------------------------------------------------------------


def test_episode_seeds_are_deterministic_and_distinct():
    seeds = [episode_seed(0, i) for i in range(50)]
    assert seeds == [episode_seed(0, i) for i in range(50)]
    assert len(set(seeds)) == 50
    assert episode_seed(1, 0) != episode_seed(0, 0)


def test_draws_are_reproducible_and_respect_the_ranges():
    base = load_scenario("paper")
    spec = Randomization()
    slots = [box.position for box in base.obstacles]
    sides = set()
    draws = []
    for i in range(40):
        seed = episode_seed(3, i)
        scenario, params = draw_episode(base, spec, seed)
        assert draw_episode(base, spec, seed) == (scenario, params)
        draws.append(json.dumps(params, sort_keys=True))
        boxes = {box.name: box for box in scenario.obstacles}
        heavy, light = boxes["heavy"], boxes["light"]
        assert params["heavier"] == "heavy"
        assert 2.0 <= light.mass_kg and heavy.mass_kg <= 30.0
        assert heavy.mass_kg >= 1.5 * light.mass_kg
        assert params["mass_ratio"] == pytest.approx(heavy.mass_kg / light.mass_kg)
        for box in scenario.obstacles:
            assert 0.3 <= box.friction <= 0.6
            assert abs(box.yaw) <= math.radians(10.0) + 1e-12
            assert min(max(abs(box.position[0] - x), abs(box.position[1] - y))
                       for x, y in slots) <= 0.05 + 1e-12
            assert params["obstacles"][box.name]["mass_kg"] == box.mass_kg
        assert max(abs(a - b) for a, b in zip(scenario.start, base.start, strict=True)) <= 0.02
        assert abs(scenario.start_yaw - base.start_yaw) <= math.radians(2.0) + 1e-12
        assert 0.0 <= params["noise_level"] <= 1.0
        assert scenario.perception.position_noise_m == pytest.approx(0.01 * params["noise_level"])
        assert scenario.pushes == base.pushes and params["push"] is None
        assert scenario.duration_s == base.duration_s and scenario.goal == base.goal
        sides.add(heavy.position[1] > 0)
    assert sides == {True, False}  # the heavy box is drawn on both sides
    assert len(set(draws)) == len(draws)
    other = [json.dumps(draw_episode(base, spec, episode_seed(4, i))[1], sort_keys=True)
             for i in range(40)]
    assert not set(other) & set(draws)


def test_overlapping_draws_are_redrawn():
    base = load_scenario("paper", ["obstacles.heavy.position=[1.0,-0.16]",
                                   "obstacles.light.position=[1.0,0.16]"])
    spec = Randomization(position_jitter_m=0.05, shuffle_positions=False)
    for i in range(30):
        # Centres 0.32 m apart ± 0.1: without redraws about a third of the draws would overlap.
        _, params = draw_episode(base, spec, episode_seed(0, i))
        assert draw_episode(base, spec, episode_seed(0, i))[1] == params
        (xa, ya), (xb, yb) = (params["obstacles"][name]["position"] for name in ("heavy", "light"))
        assert math.hypot(xa - xb, ya - yb) >= 0.3 - 1e-9  # the 0.3 m cubes' inscribed disks


def test_pushes_are_drawn_in_range():
    base = load_scenario("paper")
    spec = Randomization(push_probability=1.0, push_force_n=(30.0, 50.0),
                         push_start_s=(2.0, 3.0), push_duration_s=0.1)
    for i in range(10):
        scenario, params = draw_episode(base, spec, episode_seed(0, i))
        (push,) = scenario.pushes
        assert 2.0 <= push.start_s <= 3.0 and push.duration_s == 0.1
        assert 30.0 <= math.hypot(*push.force_n) <= 50.0 and push.force_n[2] == 0.0
        assert params["push"]["force_n"] == list(push.force_n)
    with pytest.raises(ScenarioError, match=r"randomize\.push_start_s"):
        spec.check(dataclasses.replace(base, duration_s=2.5))


# --------------------------------------------------------------------------------------------
# Records and report
# --------------------------------------------------------------------------------------------


def test_wilson_interval_known_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-5)
    for k, n in [(1, 3), (7, 9), (81, 263), (0, 1), (40, 40)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    for k, n in [(3, 2), (-1, 2), (0, 0)]:
        with pytest.raises(ValueError):
            wilson_interval(k, n)


def record(episode, method, *, reached, fell=False, h_heavy=1.0, priority=(), t=None, ratio=2.0,
           mu=0.4, wall=1.0):
    return {"episode": episode, "method": method, "reached_goal": reached, "fell": fell,
            "status": "reached" if reached else "fell" if fell else "timeout",
            "min_h": {"heavy": h_heavy, "light": 0.5}, "priority": list(priority),
            "time_to_goal_s": t, "wall_time_s": wall, "real_time_factor": 1 / wall,
            "params": {"heavier": "heavy", "mass_ratio": ratio, "mean_friction": mu}}


def test_summarize_is_a_pure_function_of_the_records():
    records = []
    for i in range(20):
        records.append(record(i, "baseline", reached=i % 4 == 0, fell=i % 4 == 1,
                              h_heavy=-0.1 if i % 5 == 0 else 0.2, t=10.0 + i if i % 4 == 0
                              else None, ratio=1.5 + i, mu=0.3 + 0.01 * i))
        records.append(record(i, "cbf", reached=i % 2 == 0, t=12.0 if i % 2 == 0 else None,
                              priority=("heavy", "light") if i % 3 else ("light", "heavy"),
                              ratio=1.5 + i, mu=0.3 + 0.01 * i))
    report = summarize(records)
    shuffled = [dict(r, wall_time_s=random.Random(i).random()) for i, r in enumerate(records)]
    random.Random(0).shuffle(shuffled)
    assert summarize(shuffled) == report
    base, cbf = report["methods"]["baseline"], report["methods"]["cbf"]
    assert base["episodes"] == 20 and base["success"]["count"] == 5
    assert base["success"]["ci95"] == list(wilson_interval(5, 20))
    assert base["fall"]["count"] == 5 and base["primary_cbf_violation"]["count"] == 4
    assert base["mass_order_accuracy"] is None  # baseline has no priority list
    assert base["median_time_to_goal_s"] == 18.0
    assert cbf["mass_order_accuracy"]["count"] == 13 and cbf["mass_order_accuracy"]["n"] == 20
    assert cbf["statuses"] == {"reached": 10, "timeout": 10}
    bins = report["bins"]["mass_ratio"]
    assert len(bins["edges"]) == 3  # 20 episodes: two equal-count bins
    assert [b["n"] for b in bins["methods"]["cbf"]] == [10, 10]


def test_torn_last_line_is_ignored_and_a_corrupt_line_is_an_error(tmp_path):
    path = tmp_path / EPISODES_FILE
    good = json.dumps({"episode": 0, "method": "baseline"}) + "\n"
    path.write_text(good + '{"episode": 1, "meth')
    assert read_records(path) == [{"episode": 0, "method": "baseline"}]
    path.write_text("{nope\n" + good)
    with pytest.raises(SweepError, match=f"{EPISODES_FILE}:1: not a JSON record"):
        read_records(path)


# --------------------------------------------------------------------------------------------
# Sweeps (MuJoCo episodes in worker processes)
# --------------------------------------------------------------------------------------------


def test_sweep_writes_records_config_and_report(reference):
    records = comparable(reference)
    assert [(r["episode"], r["method"]) for r in records] == [(i, "baseline") for i in range(N)]
    for r in records:
        assert r["seed"] == episode_seed(SEED, r["episode"])
        assert r["params"]["heavier"] == "heavy" and r["status"] == "timeout"
        assert set(r["true_masses_kg"]) == {"heavy", "light"}
    config = json.loads((reference / SWEEP_FILE).read_text())
    assert (config["n"], config["methods"], config["seed"]) == (N, ["baseline"], SEED)
    assert config["scenario"]["duration_s"] == 0.3
    report = json.loads((reference / "report.json").read_text())
    assert report["methods"]["baseline"]["episodes"] == N
    assert "| baseline | 3 |" in (reference / "report.md").read_text()
    for png in ("success_vs_mass_ratio.png", "success_vs_friction.png"):
        assert (reference / png).read_bytes()[:4] == b"\x89PNG"


def test_sweep_is_reproducible_across_worker_counts(reference, tmp_path):
    result = sweep(tmp_path, workers=2)
    assert result.done == N
    assert comparable(tmp_path) == comparable(reference)
    assert (tmp_path / "report.json").read_text() == (reference / "report.json").read_text()


def test_resume_after_a_crash_loses_nothing_and_repeats_nothing(reference, tmp_path):
    shutil.copy(reference / SWEEP_FILE, tmp_path / SWEEP_FILE)
    lines = (reference / EPISODES_FILE).read_bytes().splitlines(keepends=True)
    (tmp_path / EPISODES_FILE).write_bytes(lines[0] + lines[1][: len(lines[1]) // 2])
    result = sweep(tmp_path, resume=True)
    assert (result.ran, result.done, result.interrupted) == (N - 1, N, False)
    assert comparable(tmp_path) == comparable(reference)
    assert (tmp_path / EPISODES_FILE).read_bytes().startswith(lines[0])
    assert (tmp_path / "report.json").read_text() == (reference / "report.json").read_text()
    assert (tmp_path / "report.md").read_text() == (reference / "report.md").read_text()
    assert sweep(tmp_path, resume=True).ran == 0  # nothing left to run


def test_existing_results_need_resume_and_the_same_sweep(reference, tmp_path, capsys):
    shutil.copytree(reference, tmp_path, dirs_exist_ok=True)
    argv = ["sweep", "paper", "--n", str(N), "--method", "baseline", "--seed", str(SEED),
            "--out", str(tmp_path), "--workers", "1", "--set", *SETS]
    line = one_error_line(capsys, 2, argv)
    assert str(tmp_path / EPISODES_FILE) in line and "--resume" in line
    with pytest.raises(SweepError, match=r"different sweep \(n is 3 there, 4 now\)"):
        sweep(tmp_path, n=4, resume=True)
    base, spec = load_sweep_scenario("paper", ["duration_s=0.4"])
    with pytest.raises(SweepError, match=r"scenario.duration_s is 0.3 there, 0.4 now"):
        run_sweep(base, spec, n=N, methods=["baseline"], seed=SEED, out_dir=tmp_path,
                  resume=True)
    assert comparable(tmp_path) == comparable(reference)  # untouched


def test_sigint_keeps_finished_episodes_and_resume_completes(reference, tmp_path, capsys):
    argv = ["sweep", "paper", "--n", str(N), "--method", "baseline", "--seed", str(SEED),
            "--out", str(tmp_path), "--workers", "1", "--set", *SETS]
    process = subprocess.Popen([sys.executable, "-m", "safewalk.cli", *argv],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    episodes = tmp_path / EPISODES_FILE
    deadline = time.monotonic() + 120.0
    while not (episodes.exists() and episodes.stat().st_size) and time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120.0)
    assert process.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    done = read_records(episodes)
    assert 1 <= len(done) < N and episodes.read_bytes().endswith(b"\n")
    assert json.loads((tmp_path / "report.json").read_text())["episodes"] == len(done)
    assert main([*argv, "--resume"]) == 0
    assert comparable(tmp_path) == comparable(reference)
    assert (tmp_path / "report.json").read_text() == (reference / "report.json").read_text()
    assert f"episodes done: {N}/{N}" in capsys.readouterr().out


def test_ray_backend_gives_the_local_results(reference, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'safewalk[ray]')")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)  # a local instance of 2 CPUs
    try:
        result = sweep(tmp_path, backend="ray", workers=2)
    except SweepError as err:
        if "cannot start Ray" not in str(err):
            raise
        pytest.skip(f"Ray is installed but cannot start here: {err}")
    assert result.done == N
    assert not ray.is_initialized()  # the sweep shut down the instance it started
    assert comparable(tmp_path) == comparable(reference)
    assert (tmp_path / "report.json").read_text() == (reference / "report.json").read_text()
