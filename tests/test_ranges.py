"""The parameter ranges: interval membership, their printed form and the first key outside."""

import math
from dataclasses import dataclass

from safewalk.ranges import Range, out_of_range, positive


def test_an_open_low_bound_excludes_the_bound_and_a_closed_one_includes_it():
    assert not positive(1.0).contains(0.0) and positive(1.0).contains(1.0)
    assert Range(0.0, 1.0).contains(0.0) and not Range(0.0, 1.0).contains(1.0 + 1e-12)
    assert not Range(-math.inf, math.inf).contains(math.nan)


def test_a_range_prints_as_its_interval_and_unit():
    assert str(positive(2.0, "m")) == "(0, 2] m"
    assert str(Range(-0.5, 0.5)) == "[-0.5, 0.5]"


@dataclass
class _Table:
    gain: float
    limits: tuple[float, ...]


def test_out_of_range_names_the_first_key_outside_and_every_entry_of_a_tuple_counts():
    ranges = {"gain": positive(10.0, "1/s"), "limits": Range(0.0, math.inf, "m")}
    assert out_of_range(_Table(1.0, (0.0, 3.0)), ranges) is None
    assert out_of_range(_Table(0.0, (1.0,)), ranges) == (
        "gain", "must have a value in (0, 10] 1/s, got 0.0")
    key, message = out_of_range(_Table(1.0, (1.0, math.inf)), ranges)
    assert key == "limits" and message.startswith("must have each entry a value in [0, inf] m")
