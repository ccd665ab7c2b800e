"""The one error type of scenario loading, and how a key path is shown to a user.

Every loader problem (a TOML syntax error, an unknown key, a wrong type, a value out of range,
a cross-key conflict) is a :class:`ScenarioError` that carries where it is: the source, the line
and the dotted key. Code deep in the binder or a dataclass's ``__post_init__`` only knows the
key path relative to its table; the loader fills in the rest (:mod:`safewalk.scenario.overrides`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["KeyPath", "ScenarioError", "display_key"]

KeyPath = tuple[str | int, ...]
"""Key path inside a document: table keys are str, array items are their int index."""


class ScenarioError(ValueError):
    """A scenario that cannot be loaded: names the source, line, key and what was expected.

    Attributes:
        message: What is wrong and what was expected.
        key: Dotted key as the user writes it (``obstacles[heavy].size``), or None.
        source: File path, ``builtin:NAME`` or ``--set``, or None.
        line: 1-based line in the source file where the key is written, or None.
        path: Internal key path (array items as indices) used to locate the line.
        related: Other key paths a cross-key check involved (the goal for "goal inside a box"),
            so an error caused by a ``--set`` of one of them says so.
    """

    def __init__(
        self,
        message: str,
        *,
        key: str | None = None,
        source: str | None = None,
        line: int | None = None,
        path: KeyPath | None = None,
        related: tuple[KeyPath, ...] = (),
    ) -> None:
        self.message = message
        self.path = path
        self.related = related
        self.key = key if key is not None else (display_key(path, None) if path else None)
        self.source = source
        self.line = line
        super().__init__(str(self))

    def __reduce__(self) -> tuple[Any, ...]:
        # Keep every attribute across pickling (errors travel back from sweep worker processes).
        return _restore_error, (self.message, self.key, self.source, self.line, self.path,
                                self.related)

    def __str__(self) -> str:
        where = self.source or ""
        if where and self.line is not None:
            where = f"{where}:{self.line}"
        return ": ".join(part for part in (where, self.key, self.message) if part)


def _restore_error(
    message: str, key: str | None, source: str | None, line: int | None,
    path: KeyPath | None, related: tuple[KeyPath, ...],
) -> ScenarioError:
    return ScenarioError(message, key=key, source=source, line=line, path=path, related=related)


def display_key(path: KeyPath | None, raw: object) -> str:
    """User-facing dotted key: array items shown by name where they have one, ``[i]`` else.

    Args:
        path: Key path inside ``raw``.
        raw: The document the path points into (its items' ``name`` keys label them), or None
            to show every array item by index.

    Returns:
        ``obstacles[heavy].size``, ``pushes[0].start_s``, ``controller.hlip.t_ssp``.
    """
    out = ""
    node = raw
    for part in path or ():
        if isinstance(part, int):
            item = node[part] if isinstance(node, list) and 0 <= part < len(node) else None
            name = item.get("name") if isinstance(item, Mapping) else None
            out += f"[{name}]" if isinstance(name, str) and name else f"[{part}]"
            node = item
        else:
            out += f".{part}" if out else part
            node = node.get(part) if isinstance(node, Mapping) else None
    return out
