"""The sweep's episode store: ``episodes.jsonl``, one JSON line per finished episode.

Crash safety: only the parent process writes the file; each finished episode is one
``os.write`` of a complete line to the file opened ``O_APPEND``, then fsync. A sweep killed at
any point (even SIGKILL) keeps every episode already written; at worst the last line is torn,
and the next ``--resume`` truncates it and runs that episode again.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safewalk.io import to_json_ready

__all__ = ["EPISODES_FILE", "WALL_TIME_FIELDS", "Appender", "SweepError", "read_records"]

EPISODES_FILE = "episodes.jsonl"
WALL_TIME_FIELDS = ("wall_time_s", "real_time_factor")
"""Summary fields that depend on the machine's speed: never used by the report or compared."""


class SweepError(ValueError):
    """A sweep that cannot start or continue: an existing or foreign output, a corrupt file."""


def _parse_lines(data: bytes, name: str) -> tuple[list[dict[str, Any]], int]:
    """Records of a JSON-lines file's complete lines, and the byte length of those lines.

    A last line without its newline is torn (the write was cut off) and left out.
    """
    end = data.rfind(b"\n") + 1
    records = []
    for number, line in enumerate(data[:end].splitlines(), start=1):
        try:
            record = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise SweepError(f"{name}:{number}: not a JSON record ({err})") from None
        if not (isinstance(record, dict) and isinstance(record.get("episode"), int)
                and isinstance(record.get("method"), str)):
            raise SweepError(f"{name}:{number}: not an episode record (no episode and method)")
        records.append(record)
    return records, end


def read_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The episode records of an ``episodes.jsonl``, a torn last line ignored.

    Args:
        path: The file; a missing file has no records.

    Returns:
        Records in file (completion) order.

    Raises:
        SweepError: A complete line that is not an episode record.
    """
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return []
    return _parse_lines(data, str(path))[0]


class Appender:
    """The parent's append-only handle on ``episodes.jsonl``, locked against a second sweep.

    Args:
        path: The file (created if missing).

    Raises:
        SweepError: Another sweep holds the file's lock.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise SweepError(f"{path} is being written by another sweep") from None

    def load(self) -> list[dict[str, Any]]:
        """Read the records and truncate a torn last line (appends must start on a new line)."""
        data = self.path.read_bytes()
        records, end = _parse_lines(data, str(self.path))
        if end < len(data):
            os.ftruncate(self.fd, end)
            os.fsync(self.fd)
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one record as one line, durably."""
        line = json.dumps(to_json_ready(record), sort_keys=True, allow_nan=False) + "\n"
        data = line.encode("utf-8")
        written = os.write(self.fd, data)
        while written < len(data):  # only on a short write (disk full): finish the line
            written += os.write(self.fd, data[written:])
        os.fsync(self.fd)

    def close(self) -> None:
        """Close the file, which releases the lock."""
        os.close(self.fd)
