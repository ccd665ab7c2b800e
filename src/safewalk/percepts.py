"""What the controller perceives of the world, as the layers above perception see it (no MuJoCo).

``safewalk.world.perception`` produces these from the simulation; the behaviour and estimation
layers consume them. Masses and contact forces are never part of a percept.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class BoxView(NamedTuple):
    """The boxes as perceived at one instant: pose, twist and geometry, never mass.

    Attributes:
        positions: Box centres, world (n, 3) [m].
        velocities: Box linear velocities, world (n, 3) [m/s].
        half_depths: Half extent of each box footprint along the robot's heading (n,) [m].
        half_sizes: Half edge lengths of each footprint (n, 2) [m].
        yaws: Box yaws (n,) [rad].
    """

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    half_depths: NDArray[np.float64]
    half_sizes: NDArray[np.float64]
    yaws: NDArray[np.float64]
