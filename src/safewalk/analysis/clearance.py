"""The true clearance between the robot's legs and a box (ground truth for metrics).

The CBFs act on one point, the horizontal pelvis position φ. For ``h ≥ 0`` to mean that no part
of the robot touches a box, the margin ζ must cover how far the robot's geometry reaches from
φ at box height (legs and feet). This module measures the gap between that geometry and a box's
circumscribed cylinder from MuJoCo's collision geometry, which the controller never reads: the
margin study (``safewalk.experiments.margin``) sizes ζ with it and the runner reports it.

Cassie's leg collision geoms are capsules (shin, tarsus, foot). A capsule is the set of points
within radius ρ of a segment [a, b]. Its part that can touch a box of height H is the part of
the segment with z ≤ H + ρ; the gap to a vertical cylinder is the horizontal distance from the
cylinder's axis to that clipped segment, less ρ and the cylinder's radius.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray


def capsule_geoms(model: mujoco.MjModel, geoms: Sequence[int]) -> NDArray[np.intp]:
    """The capsule collision geoms among ``geoms`` (those with a contype or conaffinity bit)."""
    out = [g for g in geoms
           if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
           and (model.geom_contype[g] or model.geom_conaffinity[g])]
    return np.array(out, dtype=np.intp)


def capsule_segments(model: mujoco.MjModel, data: mujoco.MjData,
                     geoms: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                       NDArray[np.float64]]:
    """World end points and radii of capsule geoms.

    Returns:
        ``(a, b, radius)``: end points (n, 3) [m] and radii (n,) [m]; a capsule's segment runs
        along its local z axis over ± its half-length.
    """
    centres = data.geom_xpos[geoms]
    axes = data.geom_xmat[geoms].reshape(-1, 3, 3)[:, :, 2]
    half = model.geom_size[geoms, 1][:, None]
    return centres - half * axes, centres + half * axes, model.geom_size[geoms, 0].copy()


def disk_clearance(model: mujoco.MjModel, data: mujoco.MjData, geoms: NDArray[np.intp],
                   centre_xy: NDArray[np.float64], radius: float, height: float) -> float:
    """Horizontal gap between the robot's low geometry and a vertical disk (cylinder) [m].

    The cylinder of ``radius`` about ``centre_xy`` up to ``height`` circumscribes a box; a
    negative value means some capsule reaches into it (it may touch the box).

    Args:
        model: Compiled model.
        data: Data after a forward pass.
        geoms: Capsule geoms (``capsule_geoms``).
        centre_xy: Cylinder axis x, y [m].
        radius: Cylinder radius r [m].
        height: Cylinder height [m].

    Returns:
        min over capsules of (horizontal distance from the axis to the part of the segment
        with z ≤ height + ρ) − ρ − r [m]; +inf when no geometry is that low.
    """
    a, b, rho = capsule_segments(model, data, geoms)
    top = height + rho
    za, zb = a[:, 2], b[:, 2]
    low = np.minimum(za, zb) <= top
    if not np.any(low):
        return float("inf")
    a, b, za, zb, rho, top = a[low], b[low], za[low], zb[low], rho[low], top[low]
    # Clip each segment to z <= top: move the high end down to the crossing.
    dz = np.where(np.abs(za - zb) > 1e-12, za - zb, 1.0)
    a_c = np.where((za > top)[:, None], a + (b - a) * ((za - top) / dz)[:, None], a)
    b_c = np.where((zb > top)[:, None], b + (a - b) * ((zb - top) / -dz)[:, None], b)
    # Horizontal point-to-segment distance from the axis.
    p, q = a_c[:, :2], b_c[:, :2]
    d = q - p
    length_sq = np.einsum("ij,ij->i", d, d)
    s = np.clip(np.einsum("ij,ij->i", np.asarray(centre_xy)[None, :2] - p, d)
                / np.where(length_sq > 1e-12, length_sq, 1.0), 0.0, 1.0)
    closest = p + s[:, None] * d
    gap = np.hypot(closest[:, 0] - centre_xy[0], closest[:, 1] - centre_xy[1]) - rho - radius
    return float(gap.min())
