"""Scenario output: the resolved scenario as a JSON-ready dict and as TOML that loads back.

Both write every field, controller defaults included, so a result records exactly what ran
and ``safewalk scenario show`` prints a file that reproduces it.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import tomli_w

from safewalk.scenario.schema import Scenario

__all__ = ["scenario_to_dict", "scenario_to_toml"]


def _plain(value: Any) -> Any:
    """Dataclasses → dicts, tuples → lists (JSON/TOML-ready); None fields are left out.

    TOML has no null, and the loader reads a missing optional key as None.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The resolved scenario as a JSON-ready dict (every controller default included).

    ``scenario_from_dict`` of this dict without its ``source`` key gives an equal scenario.
    """
    return _plain(scenario)


_MULTILINE_ARRAY = re.compile(r"\[\n((?: {4}[^\n\[\]{}]*,\n)+)\]")


def scenario_to_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML: loading the text gives an equal scenario.

    Empty ``obstacles``/``walls``/``pushes`` arrays are left out (they are the defaults).
    tomli_w writes every array one item per line; arrays of scalars are joined back onto one
    line, which is the same TOML value.
    """
    data = scenario_to_dict(scenario)
    data.pop("source")
    for key in ("obstacles", "walls", "pushes"):
        if not data[key]:
            del data[key]
    body = tomli_w.dumps(data)
    body = _MULTILINE_ARRAY.sub(
        lambda m: "[" + ", ".join(item.strip()[:-1] for item in m.group(1).splitlines()) + "]",
        body,
    )
    return f"# safewalk scenario {scenario.name!r}, resolved from {scenario.source}\n{body}"
