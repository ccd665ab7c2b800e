"""Planar frames, angles and quaternions shared by every layer (numpy only, no MuJoCo).

Conventions: world frame z up; quaternions are (w, x, y, z), unit, body → world; angles in
radians. The heading frame of a robot walking with yaw ψ has its x axis (sagittal) along
(cos ψ, sin ψ) and its y axis (lateral) to the robot's left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Coordinates = Sequence[float] | NDArray[np.float64]
"""Numbers read one by one: a tuple or a float array (a quaternion, an xy point)."""

GRAVITY = 9.81
"""Standard gravity g [m/s²]: the value of MuJoCo's default ``<option gravity>``, used by every
model of the robot (H-LIP, estimators) so that the models and the simulation agree."""


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [−π, π) [rad]."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def yaw_quat(yaw: float) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation by ``yaw`` about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_mul(a: Coordinates, b: Coordinates) -> NDArray[np.float64]:
    """Hamilton product a ⊗ b of quaternions (w, x, y, z): the rotation b, then a."""
    a0, a1, a2, a3 = (float(v) for v in a)
    b0, b1, b2, b3 = (float(v) for v in b)
    return np.array((a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                     a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                     a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0))


def vector_norm(v: NDArray[np.float64]) -> float:
    """‖v‖ of a float vector, as ``np.linalg.norm(v)`` computes it: √(v · v), to the bit.

    The same BLAS dot product and a correctly rounded square root, without the wrapper's
    checks and dispatch (a few µs on a 2-vector, where this runs every tick).
    """
    return math.sqrt(v.dot(v))


def quat_yaw(q: Coordinates) -> float:
    """Yaw angle [rad] of a quaternion (heading of the body x axis in the world xy plane).

    ψ = atan2(2(wz + xy), 1 − 2(y² + z²)), the ZYX yaw; exact for a level body.
    """
    # An array's entries as Python floats: the same arithmetic, without numpy scalars' cost.
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class HeadingFrame(NamedTuple):
    """The heading frame of yaw ψ: rotations between world and (sagittal, lateral) xy.

    A named tuple of the yaw and its cosine and sine, computed once: the rotations run every
    control tick on 2-vectors, where scalar arithmetic beats numpy calls.

    Attributes:
        yaw: Heading ψ [rad].
        cos: cos ψ.
        sin: sin ψ.
    """

    yaw: float
    cos: float
    sin: float

    @classmethod
    def from_yaw(cls, yaw: float) -> HeadingFrame:
        """The frame of heading ``yaw`` [rad]."""
        yaw = float(yaw)
        return cls(yaw, math.cos(yaw), math.sin(yaw))

    def local(self, x: float, y: float) -> tuple[float, float]:
        """World (x, y) in the heading frame: (c x + s y, −s x + c y)."""
        c, s = self.cos, self.sin
        return c * x + s * y, -s * x + c * y

    def world(self, sagittal: float, lateral: float) -> tuple[float, float]:
        """Heading-frame (sagittal, lateral) in the world: (c a − s b, s a + c b)."""
        c, s = self.cos, self.sin
        return c * sagittal - s * lateral, s * sagittal + c * lateral

    def to_local(self, xy: Coordinates) -> NDArray[np.float64]:
        """World xy (at least 2 entries) as a heading-frame array (2,)."""
        return np.array(self.local(float(xy[0]), float(xy[1])))

    def to_world(self, xy: Coordinates) -> NDArray[np.float64]:
        """Heading-frame xy (at least 2 entries) as a world array (2,)."""
        return np.array(self.world(float(xy[0]), float(xy[1])))

    def clip_local(self, x: float, y: float, backward: float, forward: float,
                   lateral: float) -> tuple[float, float]:
        """World velocity (x, y) in the heading frame, clipped to the walking speed box.

        Args:
            x: World x component [m/s].
            y: World y component [m/s].
            backward: Largest backward speed (≥ 0) [m/s].
            forward: Largest forward speed [m/s].
            lateral: Largest sideways speed either way [m/s].

        Returns:
            (sagittal, lateral) within [−backward, forward] × [−lateral, lateral] [m/s].
        """
        sagittal, side = self.local(x, y)
        return (min(max(sagittal, -backward), forward), min(max(side, -lateral), lateral))
