"""Ground truth from MuJoCo for metrics and tests: contact forces, friction, body clearance.

The controller never imports this module: it reads MuJoCo's contact list and collision
geometry, which a real robot does not have (a test guards that, ``tests/test_layers.py``). Its
jobs: check the controller's estimates (the interaction force f̂ against the true robot–box
force), the scene (that the box–floor contact really has the scenario's μ and the feet keep
theirs: the tests' ``truth_checks.py`` builds those checks on the readers here), and the safety
margin (how close the robot's legs really came to each box).

Contact forces. MuJoCo's convention (checked in ``tests/test_boxes.py`` by a box resting on the
floor, whose floor force must be ``+m g`` up): for contact ``i``, ``mj_contactForce`` returns
``f_c = [f_n, f_t1, f_t2, τ…]`` in the contact frame, whose rows are the unit vectors ``frame =
[n; t1; t2]`` in world coordinates, with the normal ``n`` pointing from ``geom1`` to ``geom2``.
A positive (repulsive) ``f_n`` pushes ``geom2`` along ``+n``, so the force that ``geom1`` exerts
on ``geom2`` is, in the world frame, ``f_w = frameᵀ f_c[:3]``, and ``geom2`` exerts ``−f_w`` on
``geom1``.

Read forces after a completed ``mj_step`` (or ``mj_forward``): after ``mj_step1`` alone the
constraint forces are stale.

Clearance. The CBFs act on one point, the horizontal pelvis position φ. For ``h ≥ 0`` to mean
that no part of the robot touches a box, the margin ζ must cover how far the robot's geometry
reaches from φ at box height (legs and feet). The gap between that geometry and a box's
circumscribed cylinder comes from MuJoCo's collision geometry: the margin study (``safewalk
margin``) sizes ζ with it and the runner reports it. Cassie's leg collision geoms are capsules
(shin, tarsus, foot). A capsule is the set of points within radius ρ of a segment [a, b]. Its
part that can touch a box of height H is the part of the segment with z ≤ H + ρ; the gap to a
vertical cylinder is the horizontal distance from the cylinder's axis to that clipped segment,
less ρ and the cylinder's radius.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "box_geoms",
    "capsule_geoms",
    "capsule_segments",
    "contact_forces_on",
    "disk_clearance",
    "robot_box_forces",
]

FLOOR_GEOM = "floor"
"""Name of the floor geom in the Menagerie scene."""


def box_geoms(model: mujoco.MjModel, box_bodies: Sequence[int]) -> NDArray[np.intp]:
    """The collision geom of each box body (the scene gives each box exactly one).

    Args:
        model: Compiled model.
        box_bodies: Body ids of the boxes.

    Returns:
        ``(n,)`` geom ids, in the order of ``box_bodies``.

    Raises:
        ValueError: A body does not have exactly one geom.
    """
    geoms = []
    for body in box_bodies:
        if model.body_geomnum[body] != 1:
            raise ValueError(f"body {body} ({model.body(body).name!r}) has "
                             f"{model.body_geomnum[body]} geoms, expected 1")
        geoms.append(int(model.body_geomadr[body]))
    return np.array(geoms, dtype=np.intp)


def _active_contacts(data: mujoco.MjData) -> NDArray[np.intp]:
    """Indices of the contacts that take part in the constraint solve (``efc_address ≥ 0``).

    Excluded contacts (and contacts inside a margin gap) have no constraint rows and no force.
    """
    return np.flatnonzero(data.contact.efc_address[: data.ncon] >= 0)


def _membership(
    model: mujoco.MjModel, geoms: Sequence[int] | NDArray[np.integer]
) -> NDArray[np.bool_]:
    """``(ngeom,)`` mask of the given geoms: a table look-up per contact, cheaper than isin."""
    mask = np.zeros(model.ngeom, dtype=bool)
    mask[np.asarray(geoms, dtype=np.intp)] = True
    return mask


def contact_forces_on(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    sources: Sequence[int] | NDArray[np.integer],
    targets: Sequence[int] | NDArray[np.integer],
) -> NDArray[np.float64]:
    """Total contact force that any of the ``sources`` geoms exerts on each ``targets`` geom.

    ``F_j = Σ_i s_ij frameᵢᵀ f_c,i[:3]`` over the active contacts ``i`` between a source and
    target ``j``, with ``s_ij = +1`` when the target is ``geom2`` of the contact and ``−1`` when
    it is ``geom1``. A contact between two targets that are also both sources counts for both.

    Args:
        model: Compiled model.
        data: State after a completed step or forward pass.
        sources: Geom ids exerting the force.
        targets: Geom ids receiving it.

    Returns:
        ``(len(targets), 3)`` forces [N], world frame, acting ON each target.
    """
    targets = np.asarray(targets, dtype=np.intp)
    sources = np.asarray(sources, dtype=np.intp)
    out = np.zeros((len(targets), 3))
    active = _active_contacts(data)
    if active.size == 0 or targets.size == 0:
        return out
    geom1 = data.contact.geom1[active]
    geom2 = data.contact.geom2[active]
    is_source = _membership(model, sources)
    # Row j of each mask says whether target j is geom2 (resp. geom1) of the contact.
    on2 = (geom2[None, :] == targets[:, None]) & is_source[geom1][None, :]
    on1 = (geom1[None, :] == targets[:, None]) & is_source[geom2][None, :]
    used = np.flatnonzero(on1.any(axis=0) | on2.any(axis=0))
    if used.size == 0:
        return out
    frames = data.contact.frame[active[used]].reshape(-1, 3, 3)
    local = np.zeros((used.size, 6))
    for k, i in enumerate(active[used]):
        mujoco.mj_contactForce(model, data, int(i), local[k])
    world = np.einsum("kij,ki->kj", frames, local[:, :3])  # frameᵀ f per contact
    sign = on2[:, used].astype(float) - on1[:, used].astype(float)
    return sign @ world


def robot_box_forces(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot_geoms: Sequence[int] | NDArray[np.integer],
    box_geoms: Sequence[int] | NDArray[np.integer],
) -> NDArray[np.float64]:
    """Force the whole robot exerts ON each box [N], world frame (shins and thighs included).

    Compared with the feet's force alone it shows contacts the foot-only estimate misses.

    Args:
        model: Compiled model.
        data: State after a completed step.
        robot_geoms: All robot geoms (``CassieIndex.robot_geoms``).
        box_geoms: The box geoms (:func:`box_geoms`).

    Returns:
        ``(n_boxes, 3)`` forces [N].
    """
    return contact_forces_on(model, data, robot_geoms, box_geoms)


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
