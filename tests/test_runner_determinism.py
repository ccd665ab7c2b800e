"""Same scenario, method and seed: bit-identical metrics, in-process, in a fresh interpreter and
on sweep workers; results survive a kill at any moment whole or not at all.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from safewalk.experiments.sweep import WALL_TIME_FIELDS, draw_episode, read_records, run_sweep
from safewalk.io import to_json_ready
from safewalk.runner import run_episode
from safewalk.scenario import Randomization, load_scenario

# Probing begins within these 2.5 s, and box perception is noisy: the seed matters.
NOISY = ["duration_s=2.5", "perception.position_noise_m=0.005",
         "perception.velocity_noise_mps=0.02"]


def metrics(summary):
    """Everything but the machine-dependent timing, as the JSON text the file would hold."""
    kept = {k: v for k, v in to_json_ready(summary).items() if k not in WALL_TIME_FIELDS}
    return json.dumps(kept, sort_keys=True, allow_nan=False)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    summary = run_episode(load_scenario("paper", NOISY), method="cbf", seed=3, out_dir=out)
    return summary, out


def test_same_seed_twice_in_process_is_bit_identical(reference):
    again = run_episode(load_scenario("paper", NOISY), method="cbf", seed=3)
    assert metrics(again) == metrics(reference[0])
    # Not vacuous: another seed draws other perception noise, hence another run.
    other = run_episode(load_scenario("paper", NOISY), method="cbf", seed=4)
    assert metrics(other) != metrics(reference[0])


def test_same_seed_in_a_fresh_interpreter_is_bit_identical(reference, tmp_path):
    # Another process: another hash seed, a cold numba cache or a warm one, same numbers.
    argv = [sys.executable, "-m", "safewalk.cli", "run", "paper", "--method", "cbf", "--seed",
            "3", "--out", str(tmp_path), "--quiet"]
    for key in NOISY:
        argv += ["--set", key]
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    subprocess.run(argv, check=True, capture_output=True, env=env)
    fresh = json.loads((tmp_path / "summary.json").read_text())
    written = json.loads((reference[1] / "summary.json").read_text())
    assert metrics(fresh) == metrics(written)
    log, ref_log = np.load(tmp_path / "log.npz"), np.load(reference[1] / "log.npz")
    for key in ("pelvis", "torque", "planner", "boxes"):
        np.testing.assert_array_equal(log[key], ref_log[key])


def test_sweep_workers_reproduce_a_standalone_run(tmp_path):
    base = load_scenario("paper", ["duration_s=1.5"])
    spec = Randomization()
    runs = {}
    for workers in (1, 2):
        out = tmp_path / f"workers{workers}"
        run_sweep(base, spec, n=2, methods=["cbf"], seed=11, out_dir=out, workers=workers)
        runs[workers] = sorted(read_records(out / "episodes.jsonl"), key=lambda r: r["episode"])
    for one, two in zip(runs[1], runs[2], strict=True):
        assert metrics(_episode_part(one)) == metrics(_episode_part(two))
        scenario, _ = draw_episode(base, spec, one["seed"])
        alone = run_episode(scenario, method="cbf", seed=one["seed"])
        assert metrics(alone) == metrics(_episode_part(one))


def _episode_part(record):
    """A sweep record without what the sweep adds to the episode's summary."""
    return {k: v for k, v in record.items() if k not in ("episode", "params")}


# --- nothing lost -------------------------------------------------------------------------------


def _run_command(out):
    return [sys.executable, "-m", "safewalk.cli", "run", "flat", "--set", "duration_s=1.0",
            "--out", str(out), "--quiet"]


def _check_whole_or_nothing(out):
    """Either no summary.json, or a complete summary with the log of the same run."""
    summary_path = out / "summary.json"
    if not summary_path.exists():
        return False
    summary = json.loads(summary_path.read_text())
    log = np.load(out / "log.npz")
    assert log["t"][-1] == pytest.approx(summary["sim_time_s"], abs=0.011)
    assert summary["status"] == "timeout"
    return True


# A child that runs an episode into argv[1] and, writing summary.json, touches argv[2] and
# hangs: the parent kills it there, between the log and the summary, the worst moment.
HANG_AT_SUMMARY = """
import pathlib, sys, time
import safewalk.runner.results as results
from safewalk.scenario import load_scenario

def hang(path, obj):
    pathlib.Path(sys.argv[2]).touch()
    time.sleep(120)

results.atomic_write_json = hang
results.run_episode(load_scenario("flat", ["duration_s=1.0"]), out_dir=pathlib.Path(sys.argv[1]))
"""


def _wait_for(path, process, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, "the child ended before reaching the write"
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_a_run_killed_between_its_files_leaves_no_result(tmp_path):
    out, ready = tmp_path / "out", tmp_path / "ready"
    subprocess.run(_run_command(out), check=True, capture_output=True)
    assert _check_whole_or_nothing(out)  # an older complete result is there
    process = subprocess.Popen([sys.executable, "-c", HANG_AT_SUMMARY, str(out), str(ready)])
    _wait_for(ready, process)
    process.send_signal(signal.SIGKILL)
    process.wait()
    # The new log is in, the old summary was withdrawn first: no mismatched pair, no result.
    assert not (out / "summary.json").exists()
    assert not _check_whole_or_nothing(out)
    subprocess.run(_run_command(out), check=True, capture_output=True)
    assert _check_whole_or_nothing(out)


def test_a_run_killed_at_any_moment_leaves_the_whole_result_or_none(tmp_path):
    start = time.perf_counter()
    subprocess.run(_run_command(tmp_path / "timing"), check=True, capture_output=True)
    full = time.perf_counter() - start
    outcomes = []
    for i, fraction in enumerate((0.4, 0.9, 0.97, 1.0)):
        out = tmp_path / f"kill{i}"
        process = subprocess.Popen(_run_command(out), stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        time.sleep(fraction * full)
        process.send_signal(signal.SIGKILL)
        process.wait()
        outcomes.append(_check_whole_or_nothing(out))
    assert not outcomes[0]  # killed early: nothing
    # The next run into a directory clears what a killed one left behind.
    subprocess.run(_run_command(out), check=True, capture_output=True)
    assert _check_whole_or_nothing(out)
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "summary.json"]


def _catches_sigterm(pid):
    """Whether the process has a SIGTERM handler installed (Linux: SigCgt in /proc)."""
    with open(f"/proc/{pid}/status") as status:
        caught = next(line for line in status if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)))


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_a_terminated_run_removes_its_temporary_files(tmp_path):
    command = _run_command(tmp_path)
    command[command.index("duration_s=1.0")] = "duration_s=6.0"
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
    deadline = time.monotonic() + 60
    while not _catches_sigterm(process.pid):  # main() is running the command
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(2.0)  # importing the stack, building the scene or simulating
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert "Traceback" not in err and "safewalk: error: terminated" in err
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    if (tmp_path / "summary.json").exists():
        assert _check_whole_or_nothing(tmp_path)
