"""Facts of MuJoCo Menagerie's Cassie (``agility_cassie``) that the robot layer relies on.

Names are read from the model (nothing here is an index into it), so they hold for any scene
built around the unmodified Menagerie Cassie. Legs are ordered (left, right); each leg's motors
(hip roll, hip yaw, hip pitch, knee, toe).
"""

from __future__ import annotations

import numpy as np

MENAGERIE_NAME = "agility_cassie"
LEG_NAMES = ("left", "right")
MOTOR_JOINTS = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "foot")
SPRING_JOINTS = ("shin", "heel-spring")
PELVIS_BODY = "cassie-pelvis"
HOME_KEYFRAME = "home"

KNEE_MOTOR = MOTOR_JOINTS.index("knee")
"""Position of the knee among a leg's motors: it also drives the tarsus through the achilles rod."""
TOE_MOTOR = MOTOR_JOINTS.index("foot")
"""Position of the toe among a leg's motors: the stance toe is passive (no feed-forward)."""

FOOT_CENTRE_LOCAL = np.array([0.0084625, 0.041199, 0.0])
"""Centre of the foot capsule in the foot body frame [m] (the midpoint of its fromto)."""
FOOT_RADIUS = 0.02
"""Foot capsule radius [m]."""
FOOT_HALF_LENGTH = 0.08
"""Foot capsule half-length, centre to the end of its axis [m]."""

TOUCH_THRESHOLD_N = 10.0
"""Touch-sensor force above which a foot counts as on the floor [N]."""

FLOOR_BITS = 1
LEG_BITS = (2, 4)
"""Collision bits: the floor uses contype = conaffinity = 1; the left leg contype 2 / conaffinity
4, the right leg 4 / 2, so the legs never collide with each other. An obstacle meant to meet the
floor and both legs takes all three bits."""
OBSTACLE_BITS = FLOOR_BITS | LEG_BITS[0] | LEG_BITS[1]
