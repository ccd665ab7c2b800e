"""Whole sweeps (MuJoCo episodes in worker processes): records, resume, SIGINT, Ray."""

import json
import shutil
import signal
import subprocess
import sys
import time

import pytest

from safewalk.cli import main
from safewalk.experiments.sweep import (
    EPISODES_FILE,
    SWEEP_FILE,
    WALL_TIME_FIELDS,
    SweepError,
    episode_seed,
    read_records,
    run_sweep,
)
from safewalk.scenario import load_sweep_scenario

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
