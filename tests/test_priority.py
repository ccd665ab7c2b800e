"""Priority order of obstacles with hysteresis on estimated masses."""

from __future__ import annotations

import pytest

from safewalk.estimation.mass import MassEstimate
from safewalk.estimation.priority import PriorityOrder


def est(mass: float | None) -> MassEstimate:
    if mass is None:
        return MassEstimate.unknown("batch")
    return MassEstimate(mass, 0.1, 100, None, "batch")


def test_unknown_first_then_heavier_first():
    order = PriorityOrder().update({0: est(5.0), 1: est(None), 2: est(15.0), 3: est(None)})
    assert order == (1, 3, 2, 0)


def test_lower_bound_alone_keeps_obstacle_unknown():
    bounded = MassEstimate(None, None, 0, 40.0, "batch")
    assert PriorityOrder().update({"a": est(50.0), "b": bounded}) == ("b", "a")


def test_first_estimate_sorts_strictly_even_within_margin():
    # No incumbent yet: 11 kg goes ahead of 10 kg whatever the mapping order.
    assert PriorityOrder().update({"x": est(10.0), "y": est(11.0)}) == ("y", "x")
    assert PriorityOrder().update({"y": est(11.0), "x": est(10.0)}) == ("y", "x")


def test_small_noise_does_not_swap():
    p = PriorityOrder(margin=0.2)
    p.update({"a": est(10.0), "b": est(9.0)})
    assert p.update({"a": est(9.5), "b": est(11.0)}) == ("a", "b")  # 11 < 1.2 × 9.5
    assert p.order == ("a", "b")


def test_large_change_swaps():
    p = PriorityOrder(margin=0.2)
    p.update({"a": est(10.0), "b": est(9.0)})
    assert p.update({"a": est(9.5), "b": est(11.5)}) == ("b", "a")  # 11.5 > 11.4
    # Now b is the incumbent: a needs more than 1.2 × b to come back.
    assert p.update({"a": est(13.0), "b": est(11.5)}) == ("b", "a")


def test_swap_bubbles_past_several_incumbents():
    p = PriorityOrder(margin=0.1)
    p.update({0: est(30.0), 1: est(20.0), 2: est(10.0)})
    assert p.update({0: est(30.0), 1: est(20.0), 2: est(40.0)}) == (2, 0, 1)


def test_newly_estimated_obstacle_leaves_the_unknown_group():
    p = PriorityOrder()
    assert p.update({0: est(None), 1: est(8.0)}) == (0, 1)
    # Obstacle 0 turns out lighter: it goes last, with no hysteresis against 1.
    assert p.update({0: est(7.5), 1: est(8.0)}) == (1, 0)


def test_deterministic_ties():
    ids = {"c": est(5.0), "a": est(5.0), "b": est(None), "d": est(None)}
    first = PriorityOrder().update(ids)
    assert first == ("b", "d", "c", "a")  # arrival order among equals
    assert PriorityOrder().update(ids) == first
    p = PriorityOrder()
    p.update(ids)
    assert p.update(dict(reversed(list(ids.items())))) == first  # incumbency decides


def test_ids_are_opaque_and_mixed_types_work():
    p = PriorityOrder()
    assert p.update({0: est(2.0), "box": est(3.0), (1, 2): est(None)}) == ((1, 2), "box", 0)


def test_dropped_ids_leave_the_order():
    p = PriorityOrder()
    p.update({0: est(2.0), 1: est(3.0)})
    assert p.update({0: est(2.0)}) == (0,)
    assert p.update({}) == ()


def test_zero_margin_is_plain_sort_and_negative_rejected():
    p = PriorityOrder(margin=0.0)
    p.update({0: est(10.0), 1: est(9.0)})
    assert p.update({0: est(10.0), 1: est(10.001)}) == (1, 0)
    with pytest.raises(ValueError, match="margin"):
        PriorityOrder(margin=-0.1)
