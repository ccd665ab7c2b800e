"""The contact-aware stepping stage on perceived boxes: speed cap, pokes, push model, clip."""

import math

import numpy as np
import pytest

from safewalk.behaviour.command import REST
from safewalk.biped import LEFT, RIGHT
from safewalk.config import FootholdConfig
from safewalk.control.contact import BoxContact
from safewalk.gait.footholds import FootholdGuard
from safewalk.gait.stepping import StepPlan
from safewalk.geometry import HeadingFrame
from safewalk.percepts import BoxView

W = 0.27  # step width [m]
FOOT_L, FOOT_W = 0.10, 0.02


class Sensing:
    """The estimator's slide forces, as the stage reads them."""

    def __init__(self, forces):
        self.forces = forces

    def slide_force(self, box):
        return self.forces[box]


def stage(boxes_xy, order=(0, 1), forces=(None, 30.0), **config):
    cfg = FootholdConfig(enabled=True, **config)
    guard = FootholdGuard(cfg, 0.0, FOOT_L, FOOT_W)
    contact = BoxContact(guard, HeadingFrame.from_yaw(0.0), W, 31.0, (0.15, 0.12),
                         lambda: order, Sensing(list(forces)))
    n = len(boxes_xy)
    positions = np.array([[x, y, 0.15] for x, y in boxes_xy]).reshape(n, 3)
    contact.perceive(BoxView(positions, np.zeros((n, 3)), np.full(n, 0.15),
                             np.full((n, 2), 0.15), np.zeros(n)))
    return contact


def test_the_primary_is_never_pushable():
    assert stage([(5.0, 0.0), (5.0, 2.0)], order=(1, 0)).pushable() == [True, False]


def test_forward_cap_is_a_one_sided_position_law_on_the_foot_lanes():
    # A box centred on the left foot lane (y = W/2): its grown near face along the lane is at
    # x = 1 − 0.15 − 0.10 − 0.03 = 0.72.
    contact = stage([(1.0, W / 2)], order=(), forces=(10.0,), push_speed=0.0)
    cfg = contact.config
    assert contact.forward_cap(np.array([-1.0, 0.0])) == math.inf  # beyond the horizon
    caps = [contact.forward_cap(np.array([x, 0.0])) for x in (0.3, 0.5, 0.7, 0.72, 0.8)]
    assert caps[0] == pytest.approx(cfg.slow_gain * (0.42 + cfg.stop_depth))
    assert caps == sorted(caps, reverse=True) and caps[-1] == 0.0
    assert caps[-2] == pytest.approx(0.0, abs=1e-12)
    # A lane that would only brush the side of a box the feet may not push does not count.
    assert stage([(1.0, W / 2 + 0.16)], order=(0,), forces=(10.0,)).forward_cap(
        np.array([0.5, 0.0])) == math.inf


def test_a_lane_passing_near_a_pushable_box_side_counts_one_beside_the_primary_does_not():
    # Lateral reach of a lane into a box: half size 0.15 + foot half width 0.02 − the overlap.
    # A box the feet may push (order=()) counts from −push_overlap = 3 cm beside its side; the
    # primary (order=(0,)) only once the foot would overlap its face by min_overlap = 4 cm.
    def cap(offset, order):
        return stage([(1.0, W / 2 + offset)], order=order, forces=(10.0,)).forward_cap(
            np.array([0.5, 0.0]))

    assert cap(0.15 + 0.02 + 0.02, order=()) < math.inf
    assert cap(0.15 + 0.02 + 0.04, order=()) == math.inf
    assert cap(0.15 + 0.02 + 0.02, order=(0,)) == math.inf
    assert cap(0.15 + 0.02 - 0.03, order=(0,)) == math.inf
    assert cap(0.15 + 0.02 - 0.05, order=(0,)) < math.inf


def test_a_pushable_box_ahead_caps_the_plan_at_the_push_speed_the_primary_stops_it():
    # Left lane ended by box 0 (the primary), right lane by box 1 (pushable), same distance.
    both = [(1.0, W / 2), (1.0, -W / 2)]
    inside = np.array([0.8, 0.0])  # both lanes 8 cm into the grown footprints
    pushable_only = stage([(1.0, -W / 2)], order=(), forces=(10.0,), push_speed=0.12)
    assert pushable_only.forward_cap(inside) == pytest.approx(0.12)
    assert pushable_only.forward_cap(np.array([0.3, 0.0])) == pytest.approx(0.42)  # far: law
    assert stage(both, order=(0, 1), push_speed=0.12).forward_cap(inside) == 0.0
    assert stage([(1.0, -W / 2)], order=(), forces=(10.0,), push_speed=0.0).forward_cap(
        inside) == 0.0


def test_distance_is_to_the_nearest_grown_footprint_negative_inside():
    # From a point in front of box 0's grown footprint, and from its centre (inside).
    contact = stage([(1.0, W / 2), (5.0, 5.0)])
    grown = contact.footprints[0]
    assert contact.distance(np.array([grown.cx - grown.hx - 0.2, grown.cy])) == pytest.approx(0.2)
    assert contact.distance(np.array([grown.cx, grown.cy])) == pytest.approx(
        -min(grown.hx, grown.hy))
    assert stage([]).distance(np.array([0.0, 0.0])) == math.inf


def test_a_poke_is_asked_of_the_blocked_lanes_leg_once_per_interval():
    contact = stage([(5.0, 5.0), (1.0, -W / 2)])  # box 1 on the right lane, pushable
    com = np.array([0.72, 0.0, 0.9])
    command = contact.poke(REST, com, step_count=0)
    kick = command.kick
    assert kick is not None and kick.leg == RIGHT
    # Aimed push_depth past the near face (x = 0.85), on the lane.
    assert kick.target == pytest.approx([0.85 + contact.config.push_depth, -W / 2])
    assert (kick.reach_cap, kick.apex_height) == (0.15, 0.12)
    contact.swing_started(kicking=True, step_count=4)
    assert contact.poke(REST, com, step_count=5).kick is None
    assert contact.poke(REST, com, step_count=7).kick is not None


def test_no_poke_at_the_primary_or_far_from_a_box():
    primary = stage([(1.0, W / 2), (5.0, 5.0)])  # box 0 blocks the left lane, but it is first
    assert primary.poke(REST, np.array([0.72, 0.0, 0.9]), 0).kick is None
    far = stage([(5.0, 5.0), (1.0, W / 2)])
    assert far.poke(REST, np.array([0.0, 0.0, 0.9]), 0).kick is None
    assert far.poke(REST, np.array([0.72, 0.0, 0.9]), 0).kick.leg == LEFT


def test_push_model_resists_the_walk_while_the_foot_touches_a_known_box():
    contact = stage([(5.0, 5.0), (1.0, 0.0)], forces=(None, 31.0))
    touching = np.array([1.0 - 0.15 - FOOT_L, 0.0, 0.05])  # foot front at the face
    assert contact.push_acceleration(touching) == pytest.approx((-1.0, 0.0))
    assert contact.push_acceleration(np.array([0.3, 0.0, 0.05])) == (0.0, 0.0)
    unknown = stage([(5.0, 5.0), (1.0, 0.0)], forces=(None, None))
    assert unknown.push_acceleration(touching) == (0.0, 0.0)


def test_clear_landing_moves_the_step_back_to_the_face():
    contact = stage([(5.0, 5.0), (1.0, 0.0)], order=(1, 0), clip_landing=True)
    step = StepPlan(0.9, 0.0, (0.0, 0.0))
    cleared = contact.clear_landing(step, np.zeros(2), np.zeros(2), np.zeros(3))
    assert cleared.blocked_by == 1 and cleared.x == pytest.approx(0.72)


def test_a_pushable_box_may_be_landed_in_by_the_push_depth():
    contact = stage([(5.0, 5.0), (1.0, 0.0)], order=(0, 1), clip_landing=True)  # box 1 pushable
    step = StepPlan(0.9, 0.0, (0.0, 0.0))
    pushed = contact.clear_landing(step, np.zeros(2), np.zeros(2), np.zeros(3))
    assert pushed.blocked_by == 1
    assert pushed.x == pytest.approx(0.72 + contact.config.push_depth)
