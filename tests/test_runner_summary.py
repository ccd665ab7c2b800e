"""The summary: the contacts named before a fall, its cause; the heading error while pushing."""

import numpy as np
import pytest

from safewalk.runner.summary import PUSH_SETTLE_S, fall_cause, status_detail, yaw_error_pushing
from safewalk.world.contacts import ContactEvent


def _summary(contacts, boxes=("light",)):
    return {"contacts": contacts, "contact_impulse_ns": {b: {} for b in boxes}}


def event(start, end, body="left-foot", role="swing"):
    return {"box": "light", "body": body, "start_s": start, "end_s": end, "impulse_ns": 5.5,
            "peak_force_n": 1314.0, "phase": "navigation", "leg_role": role}


def test_a_fall_names_the_last_contacts_within_two_seconds():
    contacts = [event(1.0, 1.1), event(9.0, 9.2, "right-tarsus", "stance"), event(9.5, 9.6)]
    line = status_detail("fell", "pelvis low", None, 10.0, _summary(contacts))
    assert line.startswith("fell at 10.000 s: pelvis low; before it: ")
    assert "stance right-tarsus on 'light' 9.00-9.20 s (5.5 N·s, peak 1314 N)" in line
    assert "1.00-1.10" not in line  # long before the fall


def test_a_fall_without_contacts_says_so_and_without_boxes_says_nothing():
    assert status_detail("fell", "x", None, 10.0, _summary([event(1.0, 1.1)])).endswith(
        "no robot-box contact in the 2 s before")
    assert status_detail("fell", "x", None, 10.0, _summary([], boxes=())) == "fell at 10.000 s: x"


def _event(start, end, phase="navigation"):
    return ContactEvent("light", "left-foot", start, end, 5.0, 300.0, phase, "swing")


def test_yaw_error_while_pushing_spans_the_navigation_contacts_and_the_settling_after():
    times = np.arange(0.0, 20.0, 0.01)
    errors = np.where((times >= 5.0) & (times <= 7.0), -0.3, 0.05)  # a yaw excursion at 5–7 s
    errors[times > 15.0] = 1.0  # after the window: not counted
    events = [_event(1.0, 1.5, "probing"), _event(4.0, 4.2), _event(6.0, 6.3)]
    out = yaw_error_pushing(times, errors, events)
    assert out["window_s"] == [4.0, pytest.approx(6.3 + PUSH_SETTLE_S)]
    assert out["max_rad"] == pytest.approx(0.3)
    inside = np.abs(errors[(times >= 4.0) & (times <= 6.3 + PUSH_SETTLE_S)])
    assert out["rms_rad"] == pytest.approx(float(np.sqrt(np.mean(inside ** 2))))
    assert out["samples"] == inside.size
    assert yaw_error_pushing(times, errors, [_event(1.0, 1.5, "probing")]) is None


def test_the_fall_cause_names_the_boxes_touched_and_whether_a_leg_struck():
    contacts = [event(1.0, 1.1), event(9.0, 9.2, "right-tarsus", "stance"), event(9.5, 9.6)]
    summary = dict(_summary(contacts), fell=True)
    cause = fall_cause(summary, 10.0, probing=False)
    assert cause == {"phase": "navigation", "boxes": {"light": 11.0}, "struck_by": "leg"}
    feet = fall_cause(dict(summary, contacts=[event(9.5, 9.6)]), 10.0, probing=True)
    assert feet == {"phase": "probing", "boxes": {"light": 5.5}, "struck_by": "foot"}
    alone = fall_cause(dict(summary, contacts=[event(1.0, 1.1)]), 10.0, probing=False)
    assert alone == {"phase": "navigation", "boxes": {}, "struck_by": None}
    assert fall_cause(dict(summary, fell=False), 10.0, probing=False) is None
