"""The ``--set KEY=VALUE`` override language, and where in a file an error's key is written.

An override changes the raw TOML document before it is validated, so cross-key checks see the
final values. KEY is dotted: it walks into tables (created when missing) and into arrays of
tables by an item's ``name`` or by its index (``obstacles.heavy.mass_kg``, ``pushes.0.force_n``).
VALUE is any TOML value; text that is not one is taken as a string (``name=foo``).

:func:`locate` turns an error raised at a key path into the user's one line: the source, the
line where the key (or its table) is written, the key as the user spells it, and which
``--set`` touched the keys involved.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import tomllib

from safewalk.scenario.binder import describe, did_you_mean
from safewalk.scenario.errors import KeyPath, ScenarioError, display_key

__all__ = ["Applied", "apply_overrides", "locate", "parse_value"]

Applied = Sequence[tuple[KeyPath, str]]
"""The overrides applied to a document: the key path each one set, and its text."""


def parse_value(text: str) -> object:
    """A ``--set`` value: any TOML value, or else the text itself as a bare string."""
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    # "1\nw = 2" parses as two keys: it is not one value, so it is the text.
    if set(parsed) != {"v"}:
        return text
    return parsed["v"]


def _array_item(items: list, part: str, where: str) -> int:
    """Index of an array-of-tables item addressed by its ``name`` or by its index."""
    for i, item in enumerate(items):
        if isinstance(item, Mapping) and item.get("name") == part:
            return i
    if part.isdigit() and int(part) < len(items):
        return int(part)
    names = [str(item["name"]) for item in items if isinstance(item, Mapping) and "name" in item]
    known = f"names: {', '.join(names)}" if names else f"{len(items)} item(s), indices from 0"
    close = did_you_mean(part, names)
    hint = f"; did you mean {close!r}?" if close else ""
    raise ScenarioError(f"no item {part!r} in {where} ({known}){hint}")


def _apply_override(raw: dict[str, Any], text: str) -> KeyPath:
    """Apply one ``KEY=VALUE`` to the raw table in place; returns the key path it set."""
    key, sep, value_text = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or not all(parts):
        raise ScenarioError(f"expected KEY=VALUE (e.g. goal=[2.0,1.5]), got {text!r}",
                            source="--set")
    value = parse_value(value_text.strip())
    node: Any = raw
    path: list[str | int] = []
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = display_key(tuple(path), raw) or "the scenario"
        if isinstance(node, list):
            try:
                index = _array_item(node, part, where)
            except ScenarioError as err:
                raise ScenarioError(f"{text!r}: {err.message}", source="--set") from None
            path.append(index)
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            path.append(part)
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(
                f"{text!r}: {where} is {describe(node)}, not a table", source="--set"
            )
    return tuple(path)


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> list[tuple[KeyPath, str]]:
    """Apply ``KEY=VALUE`` strings to a raw document in place, in order (later ones win).

    Args:
        raw: The parsed TOML document.
        overrides: The ``--set`` texts.

    Returns:
        What was applied, for :func:`locate`.

    Raises:
        ScenarioError: A text that is not ``KEY=VALUE``, an array item that does not exist, or
            a key that walks into a value that is not a table (source ``--set``).
    """
    return [(_apply_override(raw, text), text) for text in overrides]


_HEADER = re.compile(r"""^\s*(\[\[?)\s*([A-Za-z0-9_\-. "']+?)\s*\]\]?\s*(#.*)?$""")
_KEY_PART = r"""(?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*')"""
_KEY = re.compile(rf"^\s*({_KEY_PART}(?:\s*\.\s*{_KEY_PART})*)\s*=")


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


def _key_lines(text: str) -> dict[tuple[str, ...], int]:
    """Best-effort map from key path (array items as their index) to the line defining it.

    A small line scanner, not a TOML parser: it reads table headers and ``key =`` lines, which
    is all the scenario files use; anything it misses just gets no line number.
    """
    lines: dict[tuple[str, ...], int] = {}
    table: tuple[str, ...] = ()
    counts: dict[tuple[str, ...], int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            name = _split_key(header.group(2))
            if header.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = (*name, str(counts[name]))
            else:
                table = name
            lines.setdefault(table, number)
            continue
        key = _KEY.match(line)
        if key:
            lines.setdefault((*table, *_split_key(key.group(1))), number)
    return lines


def locate(err: ScenarioError, raw: dict[str, Any], text: str, source: str,
           applied: Applied) -> ScenarioError:
    """Attach source, line and display key to an error raised while building ``raw``.

    An error that already names its source (a malformed ``--set``) keeps it. An error at a key
    a ``--set`` wrote has no line (the value is not in the file); every ``--set`` that wrote the
    key or a key the check involved (``err.related``) is named after the message.

    Args:
        err: The error, at a key path inside ``raw``.
        raw: The document after the overrides.
        text: The file's text ("" for a document that has none).
        source: The document's label (file path, ``builtin:NAME``).
        applied: What :func:`apply_overrides` returned.

    Returns:
        The error to raise.
    """
    if err.source is not None or err.path is None:
        return ScenarioError(err.message, key=err.key, source=err.source or source, line=err.line)
    path = err.path
    key = display_key(path, raw)

    def touches(set_path: KeyPath, target: KeyPath) -> bool:
        n = min(len(set_path), len(target))
        return set_path[:n] == target[:n]

    notes = [text_ for set_path, text_ in applied
             if any(touches(set_path, target) for target in (path, *err.related))]
    message = err.message + "".join(f" (from --set {note})" for note in notes)
    if any(touches(set_path, path) for set_path, _ in applied):
        return ScenarioError(message, key=key, source=source)
    lines = _key_lines(text)
    wanted = tuple(str(p) for p in path)
    line = next((lines[wanted[:n]] for n in range(len(wanted), 0, -1) if wanted[:n] in lines),
                None)
    return ScenarioError(message, key=key, source=source, line=line)
