import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from safewalk.io import (
    atomic_write_json,
    atomic_write_npz,
    atomic_write_text,
    remove_partial_files,
    to_json_ready,
)


def listing(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def test_text_round_trip_and_replace(tmp_path):
    path = tmp_path / "a.txt"
    assert atomic_write_text(path, "first\n") == path
    atomic_write_text(str(path), "sécond\n")
    assert path.read_text(encoding="utf-8") == "sécond\n"
    assert listing(tmp_path) == ["a.txt"]
    assert path.stat().st_mode & 0o777 == 0o644


def test_json_sorted_indented_nan_to_null(tmp_path):
    path = tmp_path / "s.json"
    obj = {"b": 1, "a": {"nan": math.nan, "inf": -math.inf, "x": 0.5},
           "np": [np.float64(2.5), np.int64(3), np.bool_(True)], "arr": np.arange(3),
           "tuple": (1, 2), "path": Path("r/x")}
    atomic_write_json(path, obj)
    text = path.read_text()
    assert text.startswith('{\n  "a": {\n    "inf": null,') and text.endswith("}\n")
    assert json.loads(text) == {
        "a": {"inf": None, "nan": None, "x": 0.5}, "arr": [0, 1, 2], "b": 1,
        "np": [2.5, 3, True], "path": "r/x", "tuple": [1, 2]}


def test_json_ready_rejects_unknown_types_with_location():
    with pytest.raises(TypeError, match=r"\$\.a\[1\]: object"):
        to_json_ready({"a": [1, object()]})
    with pytest.raises(TypeError, match="keys must be strings"):
        to_json_ready({1: 2})


def test_json_failure_leaves_nothing(tmp_path):
    with pytest.raises(TypeError):
        atomic_write_json(tmp_path / "s.json", {"bad": {1, 2}})
    assert listing(tmp_path) == []


def test_failure_mid_write_keeps_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    atomic_write_json(path, {"v": 1})

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_json(path, {"v": 2})
    assert listing(tmp_path) == ["s.json"]
    assert json.loads(path.read_text()) == {"v": 1}


def test_interrupt_mid_write_removes_temp(tmp_path):
    class Exploding:
        def __array__(self, dtype=None, copy=None):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write_npz(tmp_path / "log.npz", t=np.zeros(3), bad=Exploding())
    assert listing(tmp_path) == []


def test_npz_round_trip_exact_name(tmp_path):
    path = tmp_path / "log.data"
    t = np.linspace(0.0, 1.0, 5)
    q = np.arange(12.0).reshape(3, 4)
    atomic_write_npz(path, t=t, q=q)
    assert listing(tmp_path) == ["log.data"]
    with np.load(path) as data:
        assert sorted(data.files) == ["q", "t"]
        np.testing.assert_array_equal(data["t"], t)
        np.testing.assert_array_equal(data["q"], q)


def test_missing_directory_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "no" / "a.txt", "x")


# A child that writes half of argv[1] atomically, touches argv[2] and hangs mid-write.
HANG_MID_WRITE = """
import pathlib, sys, time

import safewalk.io as io

def write(handle):
    handle.write(b"new" * 1000)
    handle.flush()
    pathlib.Path(sys.argv[2]).touch()
    time.sleep(120)

io._atomic_write(sys.argv[1], write)
"""


def test_kill_mid_write_keeps_the_old_file_and_the_leftover_is_cleaned(tmp_path):
    dest, ready = tmp_path / "summary.json", tmp_path.parent / f"{tmp_path.name}.ready"
    atomic_write_text(dest, "old")
    process = subprocess.Popen([sys.executable, "-c", HANG_MID_WRITE, str(dest), str(ready)])
    deadline = time.monotonic() + 60
    while not ready.exists():
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert dest.read_text() == "old"  # never touched by the killed writer
    leftovers = [p for p in tmp_path.iterdir() if p != dest]
    assert len(leftovers) == 1 and leftovers[0].name.startswith(".summary.json.")
    assert remove_partial_files(tmp_path) == leftovers
    assert sorted(tmp_path.iterdir()) == [dest]
    assert remove_partial_files(tmp_path / "missing") == []
