"""The generic typed binder: a TOML table → a frozen dataclass, strictly.

:func:`build` reads the dataclass's fields and their annotations and checks the table against
them: an unknown key is an error with a "did you mean" hint, a missing required key is an
error, every value must have its field's type (``float``, ``int``, ``bool``, ``str``, a
``Literal``, a fixed or variable ``tuple``, an optional, a nested dataclass), and an ``int`` is
widened to ``float`` and an array to a tuple. The dataclass's own ``__post_init__`` then checks
values; a :class:`ScenarioError` it raises keeps its key path below the table's, and a plain
``ValueError`` whose message starts with the dotted key (the :mod:`safewalk.config` style) is
placed at that key. :func:`check_ranges` is the ``__post_init__`` check of the intervals a
dataclass declares with :class:`safewalk.ranges.Range`.

Every error is a :class:`ScenarioError` at a key path; the loader adds the source and line.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from safewalk.ranges import Range, out_of_range
from safewalk.scenario.errors import KeyPath, ScenarioError

__all__ = ["build", "check_ranges", "coerce", "describe", "did_you_mean", "unknown_key_error"]


def describe(value: object) -> str:
    """A raw value for an error message: its TOML spelling (at most 60 characters) and kind.

    Args:
        value: A value as the TOML parser returns it.

    Returns:
        ``5 (an integer)``, ``true (a boolean)``, ``'fast' (a string)``.
    """
    kind = {bool: "a boolean", str: "a string", int: "an integer", float: "a number",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)
    text = repr(value) if not isinstance(value, bool) else str(value).lower()
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({kind})"


def did_you_mean(word: str, choices: Sequence[str]) -> str | None:
    """The choice a misspelt ``word`` most likely meant, or None when none is close."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return close[0] if close else None


def unknown_key_error(key: str, valid: Sequence[str], path: KeyPath) -> ScenarioError:
    """The error for ``key`` not being a field of the table at ``path``.

    Args:
        key: The unknown key.
        valid: The table's keys.
        path: Key path of the table.

    Returns:
        An error at ``(*path, key)`` with a "did you mean" hint, or the valid keys when no key
        is close.
    """
    close = did_you_mean(key, valid)
    hint = f"did you mean {close!r}?" if close else f"expected one of: {', '.join(valid)}"
    return ScenarioError(f"unknown key; {hint}", path=(*path, key))


def check_ranges(config: object, ranges: Mapping[str, Range]) -> None:
    """Check fields of a dataclass (numbers or tuples of numbers) against their ranges.

    Meant for ``__post_init__``: the error's key path is the field's name, and :func:`build`
    puts it below the table's path. A value must also be finite, so a range open at infinity
    (``Range(1.0, math.inf)``) means "no upper limit", not that infinity is a value.

    Args:
        config: The dataclass instance.
        ranges: Field name → accepted interval.

    Raises:
        ScenarioError: At the first field with a value outside its range, naming the range
            and the value (the wording of the :mod:`safewalk.config` checks).
    """
    bad = out_of_range(config, ranges)
    if bad is not None:
        raise ScenarioError(bad[1], path=(bad[0],))


def coerce(tp: Any, value: object, path: KeyPath, default: object) -> object:
    """Check ``value`` against the annotation ``tp`` and convert it (int → float, list → tuple).

    Args:
        tp: Resolved type annotation of the field.
        value: Raw TOML value.
        path: Key path of the value, for the error.
        default: The field's default (a tuple default fixes the length of ``tuple[X, ...]``),
            or ``dataclasses.MISSING``.

    Returns:
        The converted value.

    Raises:
        ScenarioError: Wrong type or length.
        TypeError: ``tp`` is an annotation the binder does not support (a programming error
            in the dataclass, not a user's).
    """
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        # TOML has no null, so an optional field is given as its non-None type.
        options = [arg for arg in typing.get_args(tp) if arg is not type(None)]
        if len(options) != 1:
            raise TypeError(f"unsupported field type {tp!r} at {path}")
        return coerce(options[0], value, path, default)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if not any(type(value) is type(a) and value == a for a in allowed):
            raise ScenarioError(
                f"expected one of {', '.join(repr(a) for a in allowed)}, got {describe(value)}",
                path=path,
            )
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"expected an array, got {describe(value)}", path=path)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
            if isinstance(default, tuple) and default and len(value) != len(default):
                raise ScenarioError(
                    f"expected an array of {len(default)} values, got {len(value)}", path=path
                )
        else:
            item_types = list(args)
            if len(value) != len(args):
                noun = "numbers" if all(a is float for a in args) else "values"
                raise ScenarioError(
                    f"expected an array of {len(args)} {noun}, got {describe(list(value))}",
                    path=path,
                )
        return tuple(
            coerce(item_tp, item, (*path, i), dataclasses.MISSING)
            for i, (item_tp, item) in enumerate(zip(item_types, value, strict=True))
        )
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return build(tp, value, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"expected a number, got {describe(value)}", path=path)
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise ScenarioError(f"expected a finite number, got {value!r}", path=path)
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"expected an integer, got {describe(value)}", path=path)
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            noun = "a boolean (true/false)" if tp is bool else "a string"
            raise ScenarioError(f"expected {noun}, got {describe(value)}", path=path)
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def build(cls: type, raw: object, path: KeyPath, **extra: object) -> Any:
    """Build the dataclass ``cls`` from a TOML table, recursively.

    Unknown keys, missing required keys and wrong types are ScenarioErrors at their key path;
    a ValueError from the dataclass's own ``__post_init__`` becomes one at the key it names.

    Args:
        cls: Dataclass type whose fields are the table's keys.
        raw: The table.
        path: Key path of the table.
        **extra: Fields that are not TOML keys (``source``).

    Returns:
        The constructed instance.

    Raises:
        ScenarioError: The first problem, at its key path (below ``path``).
    """
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"expected a table, got {describe(raw)}", path=path)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name not in extra}
    for key in raw:
        if key not in fields:
            raise unknown_key_error(str(key), list(fields), path)
    kwargs: dict[str, object] = dict(extra)
    for name, fld in fields.items():
        if name in raw:
            default = fld.default
            if default is dataclasses.MISSING and fld.default_factory is not dataclasses.MISSING:
                default = fld.default_factory()
            kwargs[name] = coerce(hints[name], raw[name], (*path, name), default)
        elif fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
            raise ScenarioError("missing required key", path=(*path, name))
    try:
        return cls(**kwargs)
    except ScenarioError as err:
        raise ScenarioError(
            err.message,
            path=(*path, *(err.path or ())),
            related=tuple((*path, *rel) for rel in err.related),
        ) from None
    except ValueError as err:
        raise _from_value_error(str(err), path) from None


def _from_value_error(message: str, path: KeyPath) -> ScenarioError:
    """A config ``__post_init__`` message such as ``controller.hlip.t_ssp must be > 0`` → error.

    When the message starts with a dotted key inside ``path``, the error is placed at that key
    (so the line can be found) and the key is not repeated in the message.
    """
    prefix = tuple(p for p in path if isinstance(p, str))
    match = re.match(r"\s*([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)\s*(.*)", message, re.DOTALL)
    if match and tuple(match.group(1).split("."))[: len(prefix)] == prefix and match.group(2):
        return ScenarioError(match.group(2), path=tuple(match.group(1).split(".")))
    return ScenarioError(message, path=path)
