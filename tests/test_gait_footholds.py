"""Footholds clear of the boxes: segment entry, grown footprints, clipped landings, free path."""

import math

import pytest

from safewalk.config import FootholdConfig
from safewalk.gait.footholds import FootholdGuard, Footprint, segment_entry, segment_span

SQUARE = Footprint(1.0, 0.0, 1.0, 0.0, 0.25, 0.25)  # x ∈ [0.75, 1.25], y ∈ [−0.25, 0.25]


def guard(**overrides):
    config = FootholdConfig(**{"clearance": 0.03, "push_depth": 0.08, **overrides})
    return FootholdGuard(config, heading=0.0, foot_half_length=0.10, foot_half_width=0.02)


def test_segment_entry_closed_form():
    assert segment_entry(0.0, 0.0, 1.0, 0.0, SQUARE) == pytest.approx(0.75)
    assert segment_entry(0.0, 0.0, 2.0, 0.0, SQUARE) == pytest.approx(0.375)
    assert segment_entry(1.0, 0.1, 2.0, 0.1, SQUARE) == 0.0  # starts inside
    assert segment_entry(0.0, 0.3, 2.0, 0.3, SQUARE) is None  # passes beside
    assert segment_entry(0.0, 0.0, 0.7, 0.0, SQUARE) is None  # stops short
    # Diagonal p(s) = (s, 1 − s): inside once s ≥ 0.75 (x) and 1 − s ≤ 0.25 (y), the corner.
    assert segment_entry(0.0, 1.0, 1.0, 0.0, SQUARE) == pytest.approx(0.75)


def test_segment_span_enters_and_leaves():
    assert segment_span(0.0, 0.0, 2.0, 0.0, SQUARE) == pytest.approx((0.375, 0.625))
    assert segment_span(1.0, 0.1, 2.0, 0.1, SQUARE) == pytest.approx((0.0, 0.25))  # from inside
    assert segment_span(0.0, 0.0, 1.0, 0.0, SQUARE) == pytest.approx((0.75, 1.0))  # ends inside
    assert segment_span(0.0, 0.3, 2.0, 0.3, SQUARE) is None


def test_segment_entry_in_a_rotated_box():
    # The same square turned 45°: its corner points at the start along −x.
    c = s = math.sqrt(0.5)
    diamond = Footprint(1.0, 0.0, c, s, 0.25, 0.25)
    corner = 1.0 - 0.25 * math.sqrt(2.0)
    assert segment_entry(0.0, 0.0, 1.0, 0.0, diamond) == pytest.approx(corner)


def test_footprints_grow_by_the_foot_extent_and_clearance():
    g = guard()
    straight, turned = g.footprints([[1.0, 0.0, 0.15]] * 2, [[0.15, 0.15]] * 2,
                                    [0.0, math.pi / 2])
    assert (straight.hx, straight.hy) == pytest.approx((0.15 + 0.10 + 0.03, 0.15 + 0.02 + 0.03))
    # A quarter turn swaps which box axis the foot's length lies along.
    assert (turned.hx, turned.hy) == pytest.approx((0.15 + 0.02 + 0.03, 0.15 + 0.10 + 0.03))


def test_landing_is_clipped_at_the_entry_or_a_push_depth_past_it():
    g = guard()
    box = g.footprints([[1.0, 0.0]], [[0.15, 0.15]], [0.0])
    entry_x = 1.0 - 0.28
    hard = g.land([0.5, 0.0], [1.0, 0.0], box, [False])
    assert (hard.x, hard.y, hard.box) == pytest.approx((entry_x, 0.0, 0))
    assert hard.clipped == pytest.approx(1.0 - entry_x)
    push = g.land([0.5, 0.0], [1.0, 0.0], box, [True])
    assert push.x == pytest.approx(entry_x + 0.08)
    clear = g.land([0.5, 0.0], [0.6, 0.0], box, [False])
    assert (clear.x, clear.box, clear.clipped) == (0.6, -1, 0.0)


def test_a_foot_beside_a_box_may_step_out_not_deeper():
    g = guard()
    box = g.footprints([[1.0, 0.0]], [[0.15, 0.15]], [0.0])
    inside = [0.75, 0.0]  # 0.03 deep past the grown face
    out = g.land(inside, [0.5, 0.0], box, [False])
    assert (out.x, out.box) == (0.5, -1)
    deeper = g.land(inside, [0.9, 0.0], box, [False])
    assert (deeper.x, deeper.box) == pytest.approx((0.75, 0))


def test_the_nearest_box_clips():
    g = guard()
    boxes = g.footprints([[1.0, 0.0], [2.0, 0.0]], [[0.15, 0.15]] * 2, [0.0, 0.0])
    landing = g.land([0.0, 0.0], [2.5, 0.0], boxes, [True, False])
    assert landing.box == 0 and landing.x == pytest.approx(0.72 + 0.08)


def test_free_distance_along_the_heading():
    g = guard()
    box = g.footprints([[1.0, 0.0]], [[0.15, 0.15]], [0.0])
    assert g.free_distance(0.0, 0.0, box, 2.0) == pytest.approx((0.72, 0))
    assert g.free_distance(0.0, 0.5, box, 2.0) == (2.0, -1)
    assert g.free_distance(0.0, 0.0, box, 0.5) == (0.5, -1)


def test_free_distance_is_negative_inside_when_measured_from_behind():
    g = guard()
    box = g.footprints([[1.0, 0.0]], [[0.15, 0.15]], [0.0])
    distance, which = g.free_distance(0.80, 0.0, box, 1.0, behind=0.3)
    assert which == 0 and distance == pytest.approx(-0.08)


def test_a_box_passed_is_not_in_the_way_even_within_the_reach_behind():
    g = guard()
    box = g.footprints([[1.0, 0.0]], [[0.15, 0.15]], [0.0])  # x ∈ [0.72, 1.28]
    # 0.1 m past the footprint: the ray from 0.3 m behind starts inside it and leaves it.
    assert g.free_distance(1.38, 0.0, box, 1.0, behind=0.3) == (1.0, -1)
    # Just inside its far end: still in it, as deep as the reach behind measures.
    distance, which = g.free_distance(1.25, 0.0, box, 1.0, behind=0.3)
    assert which == 0 and distance == pytest.approx(-0.3)
