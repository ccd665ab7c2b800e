"""The one scenario loader: a built-in name or a TOML file, ``--set`` overrides, strict binding.

Loading goes source → TOML document → overrides → binder → located error. A
:class:`Document` is the middle of that pipeline: the parsed table with the overrides applied,
and what is needed to place an error in it. :func:`load_scenario` binds the whole document to a
:class:`~safewalk.scenario.schema.Scenario`; the sweep loader
(:mod:`safewalk.scenario.randomize`) binds its ``[randomize]`` table from the same document.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import tomllib

from safewalk.scenario.binder import build, did_you_mean
from safewalk.scenario.errors import KeyPath, ScenarioError
from safewalk.scenario.overrides import apply_overrides, locate
from safewalk.scenario.schema import Scenario

__all__ = ["Document", "builtin_names", "load_scenario", "looks_like_path", "read_document",
           "scenario_from_dict"]


def _scenario_dir() -> Any:
    return resources.files("safewalk").joinpath("scenarios")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (the ``.toml`` files shipped in ``safewalk/scenarios``)."""
    return sorted(
        entry.name.removesuffix(".toml")
        for entry in _scenario_dir().iterdir()
        if entry.name.endswith(".toml")
    )


def looks_like_path(name_or_path: str) -> bool:
    """Whether a SCENARIO argument is a file path (ends in ``.toml`` or has a separator)."""
    return name_or_path.endswith(".toml") or "/" in name_or_path or "\\" in name_or_path


def _read_source(name_or_path: str) -> tuple[str, str]:
    """Return (source label, TOML text) for a built-in name or a file path."""
    if not looks_like_path(name_or_path):
        names = builtin_names()
        if name_or_path not in names:
            close = did_you_mean(name_or_path, names)
            hint = f" (did you mean {close!r}?)" if close else ""
            raise ScenarioError(
                f"unknown scenario {name_or_path!r}{hint}; built-in scenarios: "
                f"{', '.join(names)} (or give a path to a .toml file)"
            )
        text = _scenario_dir().joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        return f"builtin:{name_or_path}", text
    path = Path(name_or_path)
    if not path.is_file():
        if path.is_dir():
            raise ScenarioError(f"scenario file is a directory, not a file: {path}")
        raise ScenarioError(f"scenario file not found: {path}{_missing_file_hint(path)}")
    try:
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"cannot read scenario file {path}: {err}") from None


def _missing_file_hint(path: Path) -> str:
    """A "did you mean" for a scenario file that is not there, or "".

    ``paper.toml`` most likely meant the built-in ``paper`` (a name ending in ``.toml`` is a
    path); otherwise a misspelt file name is matched against the ``.toml`` files beside it.
    """
    if path.suffix == ".toml" and path.parent == Path() and path.stem in builtin_names():
        return f" (did you mean the built-in scenario {path.stem!r}, without .toml?)"
    try:
        siblings = sorted(p.name for p in path.parent.glob("*.toml") if p.is_file())
    except OSError:  # an unreadable folder: no hint rather than a second error
        return ""
    close = did_you_mean(path.name, siblings)
    return f" (did you mean {str(path.with_name(close))!r}?)" if close else ""


_TOML_POSITION = re.compile(r"\(at (?:line (\d+), column (\d+)|end of document)\)$")
"""Where tomllib says it stopped: ``(at line L, column C)`` or ``(at end of document)``."""


def _statement_start(text: str, before_line: int) -> int:
    """The line on which the TOML statement running into line ``before_line`` begins.

    A statement boundary is a line ``j`` such that lines ``1..j`` alone are a valid document:
    a cut inside an array, inline table or multi-line string leaves it unclosed. The last such
    boundary before ``before_line`` ends the statements that parsed; the next line starts the
    one that did not (blank and comment lines after a boundary are boundaries themselves).

    Args:
        text: The document.
        before_line: 1-based line tomllib stopped on (one past the last line for the end of
            the document).

    Returns:
        The 1-based line of that statement's first line.
    """
    lines = text.splitlines(keepends=True)
    for boundary in range(min(before_line, len(lines) + 1) - 1, 0, -1):
        try:
            tomllib.loads("".join(lines[:boundary]))
        except tomllib.TOMLDecodeError:
            continue
        return boundary + 1
    return 1


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse a scenario's TOML text.

    Raises:
        ScenarioError: A syntax error, at the line of the statement where it is (see
            :func:`_statement_start`), with tomllib's message.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        message = str(err)
        match = _TOML_POSITION.search(message)
        if not match:
            raise ScenarioError(f"invalid TOML: {message}", source=source) from None
        message = message[: match.start()].rstrip()
        if match.group(1) is None:
            stopped, column, where = text.count("\n") + 2, 0, "the end of the file"
        else:
            stopped, column = int(match.group(1)), int(match.group(2))
            where = f"line {stopped}, column {column}"
        # tomllib reports an unterminated value (goal = [3.2, 0.0) where it noticed it: at the
        # start of a later line or at the end of the file. The mistake is on the line where
        # that value starts, so the error names that line and says where parsing stopped.
        line = _statement_start(text, stopped) if column <= 1 else stopped
        if line == stopped:
            message = f"{message} (column {column})"
        else:
            message = f"{message} (noticed at {where})"
        raise ScenarioError(f"invalid TOML: {message}", source=source, line=line) from None


def _deepcopy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _deepcopy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_deepcopy(v) for v in value]
    return value


@dataclass(frozen=True)
class Document:
    """A scenario document with its ``--set`` overrides applied, ready to bind.

    Attributes:
        source: File path, ``builtin:NAME`` or the label of a table given in Python.
        text: The file's TOML text, for error lines ("" when there is no file).
        raw: The parsed table after the overrides (the document's own copy).
        applied: The key path each override set, and its text, in order.
    """

    source: str
    text: str
    raw: dict[str, Any]
    applied: tuple[tuple[KeyPath, str], ...]

    def bind(self, cls: type, table: object, path: KeyPath, **extra: object) -> Any:
        """Build the dataclass ``cls`` from a table of this document (see ``binder.build``).

        Args:
            cls: The dataclass.
            table: The table, ``raw`` or a part of it.
            path: Key path of ``table`` inside ``raw``.
            **extra: Fields that are not TOML keys.

        Returns:
            The instance.

        Raises:
            ScenarioError: The first problem, with this document's source, line and key.
        """
        try:
            return build(cls, table, path, **extra)
        except ScenarioError as err:
            raise self.locate(err) from None

    def locate(self, err: ScenarioError) -> ScenarioError:
        """The error placed in this document: source, line, display key, ``--set`` notes."""
        return locate(err, self.raw, self.text, self.source, self.applied)


def read_document(name_or_path: str, overrides: Sequence[str] = ()) -> Document:
    """Read a built-in scenario or a TOML file and apply ``--set`` overrides to it.

    Args:
        name_or_path: Built-in name or path (see :func:`looks_like_path`).
        overrides: ``KEY=VALUE`` strings, applied in order.

    Returns:
        The document, not yet validated.

    Raises:
        ScenarioError: Unknown name, missing or unreadable file, TOML syntax error (with its
            line), or a malformed override.
    """
    source, text = _read_source(name_or_path)
    raw = _parse_toml(text, source)
    return Document(source, text, raw, tuple(apply_overrides(raw, overrides)))


def scenario_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", overrides: Sequence[str] = ()
) -> Scenario:
    """Validate a scenario given as a table (the parsed TOML document).

    Args:
        data: The table; it is not modified.
        source: Label used in error messages and stored as ``Scenario.source``.
        overrides: ``KEY=VALUE`` strings applied in order before validation.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: The first problem found.
    """
    raw = _deepcopy(data)
    document = Document(source, "", raw, tuple(apply_overrides(raw, overrides)))
    return document.bind(Scenario, raw, (), source=source)


def load_scenario(name_or_path: str, overrides: Sequence[str] = ()) -> Scenario:
    """Load and validate a built-in scenario or a TOML file, with ``--set`` overrides.

    ``name_or_path`` is a path when it ends in ``.toml`` or contains a path separator, and a
    built-in name otherwise (see :func:`builtin_names`).

    Args:
        name_or_path: Built-in name (``paper``) or path to a TOML file.
        overrides: ``KEY=VALUE`` strings, applied in order to the raw table before validation.
            VALUE is parsed as TOML (``goal=[2.0,1.5]``, ``duration_s=10``); text that is not
            valid TOML is taken as a string (``name=foo``). Dotted keys reach into tables and
            into obstacles by name (``obstacles.heavy.mass_kg=20``) and pushes by index.

    Returns:
        The validated scenario, with ``source`` set to the file path or ``builtin:NAME``.

    Raises:
        ScenarioError: Unknown name, missing file, TOML syntax error or invalid value; the
            message names the source, line, key and what was expected.
    """
    document = read_document(name_or_path, overrides)
    return document.bind(Scenario, document.raw, (), source=document.source)
