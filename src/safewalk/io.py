"""Atomic output files: a reader sees either the complete old file, the complete new one, or none.

Every writer here writes to a temporary file in the destination's directory (same file system,
so the rename is atomic), flushes and fsyncs it, then ``os.replace``-s it onto the destination
and fsyncs the directory so the rename itself survives a crash. If anything fails before the
rename, the temporary file is removed and the destination is untouched.

JSON policy: NaN and ±inf are written as ``null`` (JSON has no such numbers, and a metric that is
undefined — e.g. the time to a goal never reached — is "no value"). NumPy scalars and arrays are
converted to Python numbers and lists; tuples to lists; ``pathlib.Path`` to ``str``. Anything
else that ``json`` cannot represent is a ``TypeError`` naming where it sits in the object.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_json", "atomic_write_npz", "atomic_write_text",
           "remove_partial_files", "to_json_ready"]

# Temporary names of `_atomic_write` (mkstemp's): ".<destination name>.<8 random characters>.tmp".
_TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")


def _fsync_dir(directory: Path) -> None:
    """Persist a rename in ``directory`` (POSIX); a no-op where directories cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a directory; the rename is still atomic
    finally:
        os.close(fd)


def _atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> Path:
    """Run ``write`` on a temporary file next to ``path``, then rename it onto ``path``.

    Args:
        path: Destination. Its directory must exist.
        write: Writes the whole content to the binary file object it is given.

    Returns:
        The destination path.
    """
    dest = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates the file 0600; results are meant to be shared, so rw-r--r-- (reading
        # the umask would briefly change it for every thread of the process).
        os.chmod(tmp, 0o644)
        os.replace(tmp, dest)
    except BaseException:
        # BaseException too: a KeyboardInterrupt mid-write must not leave the temp file behind.
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(dest.parent)
    return dest


def remove_partial_files(directory: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files a killed writer left in ``directory``.

    A process killed outright (SIGKILL, power loss) cannot remove its temporary file; the
    destination itself was never touched. Call this before writing into a directory again
    (one writer per directory at a time).

    Args:
        directory: Where results are written; a missing directory holds nothing.

    Returns:
        The files removed.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    removed = []
    for candidate in directory.iterdir():
        if _TEMPORARY.match(candidate.name) and candidate.is_file():
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically.

    Args:
        path: Destination; its directory must exist.
        data: The complete content.

    Returns:
        The destination path.
    """
    return _atomic_write(path, lambda handle: handle.write(data))


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (encoded before the temporary file is created).

    Args:
        path: Destination; its directory must exist.
        text: The complete content.
        encoding: Text encoding.

    Returns:
        The destination path.
    """
    return atomic_write_bytes(path, text.encode(encoding))


def to_json_ready(obj: Any, where: str = "$") -> Any:
    """Convert ``obj`` to plain JSON types, NaN/±inf → None (see the module docstring).

    Args:
        obj: Nested dicts, lists, tuples, numbers, strings, booleans, None, NumPy values, Paths.
        where: JSONPath-like location of ``obj``, for the error message.

    Returns:
        An object ``json.dumps(..., allow_nan=False)`` accepts.

    Raises:
        TypeError: A value of another type, or a non-string dict key, naming its location.
    """
    if obj is None or isinstance(obj, (bool, str, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.generic):
        return to_json_ready(obj.item(), where)
    if isinstance(obj, np.ndarray):
        return to_json_ready(obj.tolist(), where)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: JSON object keys must be strings, got {key!r}")
            out[key] = to_json_ready(value, f"{where}.{key}")
        return out
    if isinstance(obj, (list, tuple)):
        return [to_json_ready(value, f"{where}[{i}]") for i, value in enumerate(obj)]
    raise TypeError(f"{where}: {type(obj).__name__} is not JSON serialisable")


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as JSON (sorted keys, indent 2, trailing newline) atomically.

    The object is serialised completely before any file is created, so an unserialisable value
    leaves nothing behind.

    Args:
        path: Destination; its directory must exist.
        obj: JSON-like object; NaN/±inf become ``null``.

    Returns:
        The destination path.

    Raises:
        TypeError: ``obj`` holds a value JSON cannot represent (see :func:`to_json_ready`).
    """
    text = json.dumps(to_json_ready(obj), sort_keys=True, indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def atomic_write_npz(path: str | os.PathLike[str], **arrays: Any) -> Path:
    """Write arrays to an uncompressed ``.npz`` archive atomically (``np.load`` reads it back).

    The file is written exactly at ``path``: unlike ``np.savez`` given a name, no ``.npz``
    suffix is appended.

    Args:
        path: Destination; its directory must exist.
        **arrays: Name → array-like.

    Returns:
        The destination path.
    """
    return _atomic_write(path, lambda handle: np.savez(handle, **arrays))
