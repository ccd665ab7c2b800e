"""Accepted intervals of numeric parameters, and the check that names the first one outside.

The controller's tables (``safewalk.config``), the scenario's keys (``safewalk.scenario``) and
the randomised draws declare their ranges with `Range`; `out_of_range` is the one check.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """The accepted interval of one parameter: [low, high], or (low, high] if ``open_low``.

    The bounds are generous physical plausibility limits (a COM height of 1e300 m is a typo,
    not an experiment), not tuning advice.
    """

    low: float
    high: float
    unit: str = ""
    open_low: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the interval (NaN never does)."""
        above = value > self.low if self.open_low else value >= self.low
        return bool(above and value <= self.high)

    def __str__(self) -> str:
        bracket = "(" if self.open_low else "["
        unit = f" {self.unit}" if self.unit else ""
        return f"{bracket}{self.low:g}, {self.high:g}]{unit}"


def positive(high: float, unit: str = "") -> Range:
    """The range (0, high]."""
    return Range(0.0, high, unit, open_low=True)


def out_of_range(config: object, ranges: Mapping[str, Range]) -> tuple[str, str] | None:
    """The first field of ``config`` outside its range, and why; None if all are inside.

    A field is a number or a tuple of numbers; each must be finite and in its range (so a range
    open at infinity means "no upper limit", not that infinity is a value).

    Returns:
        ``(key, message)``, the message reading ``must have a value in [low, high] unit, got
        value``; or None.
    """
    for key, bounds in ranges.items():
        value = getattr(config, key)
        values = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) and bounds.contains(v) for v in values):
            entries = "each entry " if isinstance(value, tuple) else ""
            return key, f"must have {entries}a value in {bounds}, got {value!r}"
    return None
