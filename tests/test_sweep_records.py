"""The episode store: a torn last line is ignored, a corrupt one is an error."""

import json

import pytest

from safewalk.experiments.sweep import EPISODES_FILE, SweepError, read_records
from safewalk.experiments.sweep.records import Appender


def test_torn_last_line_is_ignored_and_a_corrupt_line_is_an_error(tmp_path):
    path = tmp_path / EPISODES_FILE
    good = json.dumps({"episode": 0, "method": "baseline"}) + "\n"
    path.write_text(good + '{"episode": 1, "meth')
    assert read_records(path) == [{"episode": 0, "method": "baseline"}]
    path.write_text("{nope\n" + good)
    with pytest.raises(SweepError, match=f"{EPISODES_FILE}:1: not a JSON record"):
        read_records(path)


def test_the_appender_locks_out_a_second_sweep_and_cuts_a_torn_line(tmp_path):
    path = tmp_path / EPISODES_FILE
    path.write_text(json.dumps({"episode": 0, "method": "baseline"}) + '\n{"episode": 1, "me')
    appender = Appender(path)
    try:
        with pytest.raises(SweepError, match="being written by another sweep"):
            Appender(path)
        assert appender.load() == [{"episode": 0, "method": "baseline"}]
        appender.append({"method": "cbf", "episode": 1, "x": float("1.5")})
    finally:
        appender.close()
    assert read_records(path) == [{"episode": 0, "method": "baseline"},
                                  {"episode": 1, "method": "cbf", "x": 1.5}]
    assert path.read_text().endswith("\n")
    Appender(path).close()  # closing released the lock
