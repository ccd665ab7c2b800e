"""Interaction-force estimates, contact detection and window recording."""

from __future__ import annotations

import numpy as np
import pytest

from safewalk.estimation.force import (
    ContactDetector,
    WindowRecorder,
    blend,
    centroidal_interaction_force,
)
from safewalk.geometry import GRAVITY as G

M = 33.3


class TestCentroidal:
    def test_standing_still_no_interaction(self):
        f = centroidal_interaction_force(M, np.zeros(3), [0.0, 0.0, M * G])
        assert np.allclose(f, 0.0)

    def test_recovers_force_on_box(self):
        # Build the ground force that Newton requires for a known push on the box, then
        # check the estimate returns that push (force ON THE BOX, i.e. −force on robot).
        f_box = np.array([40.0, -15.0, -20.0])
        acc = np.array([0.3, -0.1, 0.5])
        f_ground = M * (acc - np.array([0.0, 0.0, -G])) + f_box
        assert np.allclose(centroidal_interaction_force(M, acc, f_ground), f_box)

    def test_robot_held_back_gives_forward_force_on_box(self):
        # Ground pushes the robot forward with 50 N but it does not accelerate: the box
        # resists, so the robot pushes the box forward.
        f = centroidal_interaction_force(M, np.zeros(3), [50.0, 0.0, M * G])
        assert f == pytest.approx([50.0, 0.0, 0.0])

    def test_validation(self):
        with pytest.raises(ValueError, match="com_acc"):
            centroidal_interaction_force(M, [np.nan, 0, 0], np.zeros(3))
        with pytest.raises(ValueError, match="ground_force_nominal"):
            centroidal_interaction_force(M, np.zeros(3), np.zeros(2))
        with pytest.raises(ValueError, match="total_mass"):
            centroidal_interaction_force(0.0, np.zeros(3), np.zeros(3))


class TestBlend:
    def test_endpoints_and_midpoint(self):
        a, b = np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0])
        assert np.allclose(blend(a, b, 1.0), a)
        assert np.allclose(blend(a, b, 0.0), b)
        assert np.allclose(blend(a, b, 0.25), [2.5, 2.0, 1.5])

    def test_batches(self):
        a, b = np.ones((5, 3)), np.zeros((5, 3))
        assert np.allclose(blend(a, b, 0.4), 0.4)

    @pytest.mark.parametrize("gamma", [-0.01, 1.01, float("nan")])
    def test_gamma_outside_unit_interval(self, gamma):
        with pytest.raises(ValueError, match="gamma"):
            blend(np.zeros(3), np.zeros(3), gamma)

    def test_shape_and_nan(self):
        with pytest.raises(ValueError, match="same shape"):
            blend(np.zeros(3), np.zeros(2), 0.5)
        with pytest.raises(ValueError, match="f_imp"):
            blend(np.zeros(3), [0.0, np.nan, 0.0], 0.5)


class TestContactDetector:
    def make(self):
        return ContactDetector(
            e_on=0.03, e_off=0.015, v_on=0.02, v_off=0.01, d_near=0.05, d_far=0.1, t_hold=0.02
        )

    def test_far_foot_never_starts_contact(self):
        d = self.make()
        assert not d.update(0.0, 0.2, 1.0, 0.3)

    def test_starts_on_error_or_box_motion_when_near(self):
        d = self.make()
        assert not d.update(0.0, 0.02, 0.0, 0.01)  # below e_on
        assert d.update(0.001, 0.04, 0.0, 0.01)
        d = self.make()
        assert d.update(0.0, 0.0, 0.05, 0.04)

    def test_hysteresis_and_hold_time(self):
        d = self.make()
        d.update(0.0, 0.04, 0.0, 0.0)
        assert d.update(0.01, 0.02, 0.0, 0.0)  # between e_off and e_on: stays on
        assert d.update(0.02, 0.01, 0.005, 0.0)  # quiet starts
        assert d.update(0.035, 0.01, 0.005, 0.0)  # 15 ms < t_hold
        assert d.update(0.036, 0.02, 0.005, 0.0)  # interrupted: timer restarts
        assert d.update(0.040, 0.01, 0.005, 0.0)
        assert d.update(0.059, 0.01, 0.005, 0.0)  # 19 ms
        assert not d.update(0.060, 0.01, 0.005, 0.0)  # 20 ms: off
        assert not d.active

    def test_sliding_box_keeps_contact_until_foot_leaves(self):
        d = self.make()
        d.update(0.0, 0.04, 0.2, 0.0)
        assert d.update(0.1, 0.0, 0.2, 0.0)  # error gone, box still moving: on
        assert d.update(0.2, 0.0, 0.2, 0.2)  # foot away, timer starts
        assert not d.update(0.22, 0.0, 0.2, 0.2)

    def test_restarts_after_release(self):
        d = self.make()
        d.update(0.0, 0.04, 0.0, 0.0)
        d.update(0.01, 0.0, 0.0, 0.0)
        assert not d.update(0.05, 0.0, 0.0, 0.0)
        assert d.update(0.06, 0.05, 0.0, 0.0)

    def test_validation(self):
        d = self.make()
        d.update(1.0, 0.0, 0.0, 1.0)
        with pytest.raises(ValueError, match="backwards"):
            d.update(0.5, 0.0, 0.0, 1.0)
        with pytest.raises(ValueError, match="box_speed_mps"):
            d.update(2.0, 0.0, float("nan"), 1.0)
        # The first non-finite argument is named.
        with pytest.raises(ValueError, match="tracking_error_m"):
            d.update(2.0, float("inf"), float("nan"), 1.0)
        with pytest.raises(ValueError, match="foot_box_distance_m"):
            d.update(2.0, 0.0, 0.0, float("nan"))
        with pytest.raises(ValueError, match="off-thresholds"):
            ContactDetector(e_on=0.01, e_off=0.02)
        with pytest.raises(ValueError, match="d_far"):
            ContactDetector(d_near=0.1, d_far=0.05)
        d.reset()
        assert not d.active
        d.update(0.0, 0.0, 0.0, 1.0)  # time may restart after reset


class TestWindowRecorder:
    def test_records_only_in_contact_per_obstacle_and_episode(self):
        rec = WindowRecorder()
        contact = [False, True, True, False, True, False]
        for k, on in enumerate(contact):
            t = 0.001 * k
            rec.update(0, on, t, [k, 0.0, 0.0], [0.1 * k, 0.0, 9.0], [1.0, 2.0])
            rec.update("other", k == 2, t, [0.0, k, 0.0], [0.0, 0.0])
        assert rec.n_samples(0) == 3 and rec.n_samples("other") == 1
        assert rec.n_samples("never") == 0
        episodes = rec.windows(0)
        assert [len(w) for w in episodes] == [2, 1]
        assert np.allclose(episodes[0].t, [0.001, 0.002])
        merged = rec.window(0)
        assert np.allclose(merged.f[:, 0], [1, 2, 4])
        assert merged.v.shape == (3, 2) and np.allclose(merged.v[:, 0], [0.1, 0.2, 0.4])
        assert merged.a is not None and np.allclose(merged.a, [[1.0, 2.0]] * 3)
        assert rec.window("other").a is None
        assert len(rec.window("never")) == 0 and rec.windows("never") == ()

    def test_close_ends_the_episode_like_a_sample_out_of_contact(self):
        rec = WindowRecorder()
        rec.update(0, True, 0.0, np.ones(3), np.zeros(2))
        rec.close(0)
        rec.close("never seen")  # nothing open: nothing to do
        rec.update(0, True, 0.001, np.ones(3), np.zeros(2))
        assert [len(w) for w in rec.windows(0)] == [1, 1]

    def test_max_samples(self):
        rec = WindowRecorder(max_samples=2)
        for k in range(5):
            rec.update(1, True, float(k), np.zeros(3), np.zeros(2))
        assert rec.n_samples(1) == 2 and np.allclose(rec.window(1).t, [0.0, 1.0])

    def test_validation(self):
        rec = WindowRecorder()
        rec.update(0, True, 0.0, np.zeros(3), np.zeros(2), np.zeros(2))
        with pytest.raises(ValueError, match="a must be given"):
            rec.update(0, True, 1.0, np.zeros(3), np.zeros(2))
        with pytest.raises(ValueError, match="t must increase"):
            rec.update(0, True, 0.0, np.zeros(3), np.zeros(2), np.zeros(2))
        with pytest.raises(ValueError, match="f contains"):
            rec.update(0, True, 2.0, [np.nan, 0, 0], np.zeros(2), np.zeros(2))
        with pytest.raises(ValueError, match="v must have shape"):
            rec.update(0, True, 2.0, np.zeros(3), np.zeros(4), np.zeros(2))
        with pytest.raises(ValueError, match="max_samples"):
            WindowRecorder(max_samples=0)
