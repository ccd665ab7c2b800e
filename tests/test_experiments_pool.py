"""The process-pool policy: spawn workers that ignore SIGINT, stop on terminate() and leave with
their parent."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures.process import BrokenProcessPool

import pytest

from safewalk.experiments.pool import WorkerPool

_TAG = None  # set in each worker by the initializer


def _tag(value):
    global _TAG
    _TAG = value


def _read_tag():
    return _TAG


def _interrupt_myself():
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)  # a SIGINT that is not ignored raises KeyboardInterrupt by now
    except KeyboardInterrupt:
        return os.getpid(), "interrupted"
    return os.getpid(), "ignored"


def _sleep_forever(pid_file):
    pid_file.write_text(str(os.getpid()))
    time.sleep(600)


def _alive(pid):
    try:
        with open(f"/proc/{pid}/status") as status:
            state = next(line for line in status if line.startswith("State:"))
    except FileNotFoundError:
        return False
    return "Z" not in state.split()[1]  # a zombie has exited


def _wait_until(condition, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.05)


def _pid_in(path):
    _wait_until(lambda: path.exists() and path.read_text())
    return int(path.read_text())


def test_initializer_runs_in_every_worker_after_the_policy():
    with WorkerPool(2, initializer=_tag, initargs=("ready",)) as pool:
        assert [pool.submit(_read_tag).result(timeout=60) for _ in range(4)] == ["ready"] * 4


def test_workers_ignore_sigint():
    with WorkerPool(1) as pool:
        pid, outcome = pool.submit(_interrupt_myself).result(timeout=60)
        assert outcome == "ignored" and pid != os.getpid()
        assert pool.submit(os.getpid).result(timeout=60) == pid  # the same worker, still up


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_terminate_stops_running_jobs_at_once(tmp_path):
    pool = WorkerPool(2)
    jobs = [pool.submit(_sleep_forever, tmp_path / f"{i}.pid") for i in range(2)]
    pids = [_pid_in(tmp_path / f"{i}.pid") for i in range(2)]
    begin = time.monotonic()
    pool.terminate()
    for job in jobs:
        with pytest.raises(BrokenProcessPool):
            job.result(timeout=30)
    pool.shutdown()
    assert time.monotonic() - begin < 30
    _wait_until(lambda: not any(_alive(pid) for pid in pids))


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_leaving_the_block_by_an_exception_stops_the_workers(tmp_path):
    with pytest.raises(KeyboardInterrupt), WorkerPool(1) as pool:
        pool.submit(_sleep_forever, tmp_path / "worker.pid")
        pid = _pid_in(tmp_path / "worker.pid")
        raise KeyboardInterrupt
    _wait_until(lambda: not _alive(pid))


PARENT = textwrap.dedent("""
    import pathlib, sys, time
    sys.path.insert(0, sys.argv[1])
    from safewalk.experiments.pool import WorkerPool
    from test_experiments_pool import _sleep_forever

    if __name__ == "__main__":
        pool = WorkerPool(1)
        pool.submit(_sleep_forever, pathlib.Path(sys.argv[2]))
        time.sleep(600)
""")


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_workers_leave_when_the_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    parent = subprocess.Popen([sys.executable, str(script), os.path.dirname(__file__),
                               str(tmp_path / "worker.pid")])
    try:
        worker = _pid_in(tmp_path / "worker.pid")
        assert _alive(worker)
    finally:
        parent.kill()
        parent.wait()
    _wait_until(lambda: not _alive(worker))
