"""Which way to face: the heading reference of goal navigation, and its per-step turn.

The robot faces the way it walks: on a goal path the heading to face is the path's direction,
ψ_path = atan2(g − s) from the start s to the goal g; a short move (|g − s| below
``turn_min_distance``) keeps the heading it had (a side or back step is walked as one). At the
goal the heading to face is the scenario's ``goal_yaw`` when it sets one, else ψ_path again (the
robot ends facing the way it walked).

The gait turns by rotating its heading frame at the start of each swing, by at most
``turn_step_max`` (``turn_step``): the swing foot lands turned by that angle and the pelvis
turns with it during the swing, while the stance foot keeps its yaw, so the stance hip's yaw
joint takes the whole step's turn (``docs/design.md`` §5.23). A heading more than
``turn_in_place`` away is first turned to in place, before the robot sets off.

Pure numpy/math: no MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from safewalk.geometry import wrap_angle

FACING_TOLERANCE = 1e-6
"""A heading within this of the one to face faces it [rad] (``turn_step`` lands on it exactly)."""


def path_heading(start: NDArray[np.float64], goal: NDArray[np.float64], hold: float,
                 min_distance: float) -> float:
    """The heading of the straight path from ``start`` to ``goal`` (x, y [m]) [rad].

    Args:
        start: Start x, y [m].
        goal: Goal x, y [m].
        hold: The heading kept for a short move [rad].
        min_distance: Moves shorter than this keep ``hold`` [m].

    Returns:
        atan2(g_y − s_y, g_x − s_x), or ``hold`` when |g − s| < ``min_distance``.
    """
    dx, dy = float(goal[0] - start[0]), float(goal[1] - start[1])
    if math.hypot(dx, dy) < min_distance:
        return float(hold)
    return math.atan2(dy, dx)


def turn_step(current: float, target: float, max_step: float) -> float:
    """The next step's heading: ψ + clip(wrap(ψ* − ψ), −Δ, Δ) [rad].

    Args:
        current: Heading ψ of the step that ends [rad].
        target: Heading ψ* to face [rad].
        max_step: Largest turn per step Δ [rad], ≥ 0.

    Returns:
        The new heading, wrapped to [−π, π) [rad]: ``target`` (wrapped) once within Δ of it,
        ``current`` itself once within ``FACING_TOLERANCE``.
    """
    error = wrap_angle(target - current)
    if abs(error) <= FACING_TOLERANCE:
        return current
    if abs(error) <= max_step:
        return wrap_angle(target)
    return wrap_angle(current + math.copysign(max_step, error))


def heading_between(start: float, end: float, share: float) -> float:
    """The heading a share ∈ [0, 1] of the way from ``start`` to ``end``, the short way [rad]."""
    share = min(max(float(share), 0.0), 1.0)
    return wrap_angle(start + share * wrap_angle(end - start))


def facing_error(current: float, target: float) -> float:
    """|wrap(ψ* − ψ)| [rad]."""
    return abs(wrap_angle(target - current))
