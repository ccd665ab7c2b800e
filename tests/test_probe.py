import numpy as np
import pytest

from safewalk.behaviour.probe import ProbePlanner
from safewalk.biped import LEFT, RIGHT
from safewalk.config import ProbeConfig
from safewalk.geometry import HeadingFrame

FRAME = HeadingFrame.from_yaw(0.0)

BOXES = np.array([[1.0, -0.4, 0.15], [1.0, 0.4, 0.15]])
HALF = np.array([0.15, 0.15])


def test_visits_nearest_box_first_with_the_leg_on_its_side():
    planner = ProbePlanner(ProbeConfig(), FRAME)
    target = planner.update(np.array([0.0, -0.05]), BOXES, HALF, step_completed=False)
    assert target.phase == "approach" and target.box == 0
    cfg = ProbeConfig()
    # Standoff: the right foot (pelvis − foot offset) lined up on the box centre, the foot
    # `standoff` in front of the near face at x = 0.85.
    np.testing.assert_allclose(target.standoff, [0.85 - cfg.standoff, -0.4 + cfg.foot_offset])
    # Far off laterally: first a transit point behind the standoff.
    np.testing.assert_allclose(target.goal, target.standoff - [cfg.transit_backoff, 0.0])
    assert target.kick_leg is None  # no kick while approaching
    lined_up = planner.update(np.array([0.0, -0.27]), BOXES, HALF, step_completed=False)
    np.testing.assert_allclose(lined_up.goal, lined_up.standoff)


def test_kicks_after_dwelling_then_settles_then_moves_on():
    cfg = ProbeConfig(dwell_steps=2, settle_steps=1)
    planner = ProbePlanner(cfg, FRAME)
    at = np.array([0.85 - cfg.standoff, -0.4 + cfg.foot_offset])
    phases = [planner.update(at, BOXES, HALF, step_completed=True).phase for _ in range(3)]
    assert phases[-1] == "kick"
    kick = planner.update(at, BOXES, HALF, step_completed=False)
    assert kick.kick_leg == RIGHT
    np.testing.assert_allclose(kick.kick_target, [0.85 + cfg.kick_depth, -0.4])
    planner.kick_finished()
    assert planner.update(at, BOXES, HALF, step_completed=False).phase == "settle"
    nxt = planner.update(at, BOXES, HALF, step_completed=True)
    assert nxt.box == 1 and nxt.phase == "approach"
    np.testing.assert_allclose(nxt.standoff, [0.85 - cfg.standoff, 0.4 - cfg.foot_offset])
    at2 = nxt.standoff
    for _ in range(3):
        planner.update(at2, BOXES, HALF, step_completed=True)
    assert planner.update(at2, BOXES, HALF, step_completed=False).kick_leg == LEFT


def test_leaving_the_standoff_restarts_the_dwell():
    cfg = ProbeConfig(dwell_steps=2)
    planner = ProbePlanner(cfg, FRAME)
    at = np.array([0.85 - cfg.standoff, -0.4 + cfg.foot_offset])
    planner.update(at, BOXES, HALF, step_completed=True)
    planner.update(at + np.array([0.2, 0.0]), BOXES, HALF, step_completed=True)  # pushed away
    assert planner.update(at, BOXES, HALF, step_completed=True).phase == "approach"


def _probe_both(planner):
    for box in (0, 1):
        at = planner.update(np.array([0.0, 0.4 * (2 * box - 1)]), BOXES, HALF, False).standoff
        assert planner.update(at, BOXES, HALF, step_completed=True).phase == "kick"
        planner.kick_finished()
        planner.update(at, BOXES, HALF, step_completed=True)
    return at


def test_done_after_all_boxes():
    cfg = ProbeConfig(dwell_steps=0, settle_steps=0, return_to_start=False)
    planner = ProbePlanner(cfg, FRAME)
    _probe_both(planner)
    assert planner.done
    assert planner.update(np.zeros(2), BOXES, HALF, False).phase == "done"


def test_returns_to_the_start_before_done():
    planner = ProbePlanner(ProbeConfig(dwell_steps=0, settle_steps=0), FRAME)
    at = _probe_both(planner)
    assert planner.boxes_done and not planner.done
    target = planner.update(at, BOXES, HALF, False)
    assert target.phase == "return"
    np.testing.assert_allclose(target.goal, [0.0, -0.4])  # where the first update saw it
    assert planner.update(np.array([0.0, -0.38]), BOXES, HALF, False).phase == "done"
    assert planner.done


def test_settle_steps_back_from_the_standoff():
    cfg = ProbeConfig(dwell_steps=0, settle_steps=3, retreat=0.15)
    planner = ProbePlanner(cfg, FRAME)
    at = planner.update(np.array([0.0, -0.4]), BOXES, HALF, False).standoff
    planner.update(at, BOXES, HALF, step_completed=True)
    planner.kick_finished()
    target = planner.update(at, BOXES, HALF, step_completed=False)
    assert target.phase == "settle"
    np.testing.assert_allclose(target.goal, target.standoff - [0.15, 0.0])


def test_probe_config_rejects_bad_values():
    with pytest.raises(ValueError, match="standoff"):
        ProbeConfig(standoff=-0.1)
    with pytest.raises(ValueError, match="dwell_steps"):
        ProbeConfig(dwell_steps=-1)


def test_an_unknown_box_is_poked_again_up_to_max_pokes():
    cfg = ProbeConfig(dwell_steps=0, settle_steps=0, max_pokes=2)
    probed = []
    planner = ProbePlanner(cfg, FRAME, classify=lambda box: probed.append(box) or False)
    at = planner.update(np.array([0.0, -0.3]), BOXES, HALF, False).standoff
    for _ in range(2):
        assert planner.update(at, BOXES, HALF, step_completed=True).phase == "kick"
        planner.kick_finished()
        target = planner.update(at, BOXES, HALF, step_completed=True)
    assert probed == [0, 0]  # poked twice, never known
    assert target.box == 1 and planner.poke_count(0) == 2


def test_a_standoff_never_reached_abandons_the_box_unprobed():
    cfg = ProbeConfig(approach_max_steps=5, return_to_start=False)
    classified = []
    planner = ProbePlanner(cfg, FRAME, classify=lambda box: classified.append(box) or True)
    short = np.array([0.85 - cfg.standoff - 0.12, -0.4 + cfg.foot_offset])  # 12 cm short
    boxes_seen = [planner.update(short, BOXES, HALF, step_completed=True).box for _ in range(6)]
    assert boxes_seen[:4] == [0] * 4 and boxes_seen[-1] == 1  # gave up box 0 after 5 steps
    assert planner.abandoned == [0] and planner.poke_count(0) == 0 and classified == []
    for _ in range(6):
        target = planner.update(short, BOXES, HALF, step_completed=True)
    assert planner.abandoned == [0, 1] and target.phase == "done"
