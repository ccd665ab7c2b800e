"""The summary's status line: a fall names the robot–box contacts just before it."""

from safewalk.runner.summary import status_detail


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
