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

import math
from collections.abc import Sequence

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from safewalk.kernel_types import B1, F1, F2, F2_ANY, I1, I1_32_ANY
from safewalk.safety.cbf import SegmentBarrier
from safewalk.safety.route import segment_pair_distances

__all__ = [
    "ContactForceReader",
    "box_geoms",
    "capsule_geoms",
    "contact_forces_on",
    "disk_clearance",
    "disk_clearances_nb",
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


def _membership(
    model: mujoco.MjModel, geoms: Sequence[int] | NDArray[np.integer]
) -> NDArray[np.bool_]:
    """``(ngeom,)`` mask of the given geoms: a table look-up per contact, cheaper than isin."""
    mask = np.zeros(model.ngeom, dtype=bool)
    mask[np.asarray(geoms, dtype=np.intp)] = True
    return mask


@numba.njit((I1_32_ANY, I1_32_ANY, I1_32_ANY, B1, I1), cache=True)
def _contact_signs_nb(
    geom1: NDArray[np.int32],
    geom2: NDArray[np.int32],
    efc_address: NDArray[np.int32],
    is_source: NDArray[np.bool_],
    targets: NDArray[np.intp],
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The active contacts between a source and a target, and their sign per target.

    Args:
        geom1: ``geom1`` of each contact (ncon,).
        geom2: ``geom2`` of each contact (ncon,).
        efc_address: First constraint row of each contact (ncon,); < 0 for an excluded one.
        is_source: ``(ngeom,)`` mask of the source geoms.
        targets: Target geom ids (t,).

    Returns:
        ``(used, sign)``: the indices (k,) of the contacts, in contact order, with
        ``efc_address ≥ 0`` that join a source to some target, and ``sign`` (t, k):
        ``s_jc = [target j is geom2 and geom1 a source] − [target j is geom1 and geom2 a
        source]``.

    Raises:
        ValueError: Mismatched lengths or a geom id outside ``is_source``.
    """
    n = geom1.shape[0]
    if geom2.shape[0] != n or efc_address.shape[0] != n:
        raise ValueError("geom1, geom2 and efc_address must have one entry per contact")
    n_geom = is_source.shape[0]
    used = np.empty(n, np.intp)
    sign = np.zeros((targets.shape[0], n))
    k = 0
    for i in range(n):
        g1, g2 = geom1[i], geom2[i]
        if not (0 <= g1 < n_geom and 0 <= g2 < n_geom):
            raise ValueError("contact geom id outside the model")
        if efc_address[i] < 0:
            continue
        hit = False
        for j in range(targets.shape[0]):
            s = 0.0
            if g2 == targets[j] and is_source[g1]:
                s += 1.0
                hit = True
            if g1 == targets[j] and is_source[g2]:
                s -= 1.0
                hit = True
            sign[j, k] = s
        if hit:
            used[k] = i
            k += 1
    return used[:k].copy(), np.ascontiguousarray(sign[:, :k])


@numba.njit((F2_ANY, I1, F2), cache=True)
def _world_forces_nb(
    frame: NDArray[np.float64], used: NDArray[np.intp], local: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Each used contact's force in the world frame, ``frame_cᵀ f_c[:3]`` (k, 3) [N].

    Args:
        frame: Contact frames (ncon, 9), rows ``n, t1, t2`` in world coordinates.
        used: Contact indices (k,).
        local: ``mj_contactForce`` of each used contact (k, 6), contact frame.

    Raises:
        ValueError: Mismatched shapes.
    """
    k = used.shape[0]
    if local.shape[0] != k or local.shape[1] < 3 or frame.shape[1] != 9:
        raise ValueError("frame must be (ncon, 9) and local (k, >=3) for k used contacts")
    world = np.empty((k, 3))
    for c in range(k):
        i = used[c]
        for m in range(3):
            world[c, m] = (frame[i, m] * local[c, 0] + frame[i, 3 + m] * local[c, 1]
                           + frame[i, 6 + m] * local[c, 2])
    return world


class ContactForceReader:
    """Total contact force a fixed set of source geoms exerts on each of some target geoms.

    ``F_j = Σ_i s_ij frameᵢᵀ f_c,i[:3]`` over the active contacts ``i`` between a source and
    target ``j``, with ``s_ij = +1`` when the target is ``geom2`` of the contact and ``−1`` when
    it is ``geom1``. A contact between two targets that are also both sources counts for both.
    The geom look-up tables are built once, so a reading costs one pass over the contact list
    and one ``mj_contactForce`` per contact that counts.

    Args:
        model: Compiled model.
        sources: Geom ids exerting the force.
        targets: Geom ids receiving it.
    """

    def __init__(self, model: mujoco.MjModel, sources: Sequence[int] | NDArray[np.integer],
                 targets: Sequence[int] | NDArray[np.integer]) -> None:
        self.model = model
        self._is_source = _membership(model, sources)
        self._targets = np.array(targets, dtype=np.intp).reshape(-1)

    def __call__(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """The forces now: ``data`` after a completed step or forward pass.

        Returns:
            ``(len(targets), 3)`` forces [N], world frame, acting ON each target.
        """
        if data.ncon == 0 or self._targets.size == 0:
            return np.zeros((self._targets.size, 3))
        contact = data.contact
        used, sign = _contact_signs_nb(contact.geom1, contact.geom2, contact.efc_address,
                                       self._is_source, self._targets)
        local = np.zeros((used.size, 6))
        for k, i in enumerate(used.tolist()):
            mujoco.mj_contactForce(self.model, data, i, local[k])
        # The signed sum over the contacts is a BLAS product on purpose: a plain loop sums in
        # another order than BLAS once several contacts count, and would move the last bits.
        return sign @ _world_forces_nb(contact.frame, used, local)


def contact_forces_on(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    sources: Sequence[int] | NDArray[np.integer],
    targets: Sequence[int] | NDArray[np.integer],
) -> NDArray[np.float64]:
    """Total contact force that any of the ``sources`` geoms exerts on each ``targets`` geom.

    A one-off :class:`ContactForceReader` (see there for the sum); build one to read the same
    geoms repeatedly.

    Args:
        model: Compiled model.
        data: State after a completed step or forward pass.
        sources: Geom ids exerting the force.
        targets: Geom ids receiving it.

    Returns:
        ``(len(targets), 3)`` forces [N], world frame, acting ON each target.
    """
    return ContactForceReader(model, sources, targets)(data)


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


def capsule_geoms(model: mujoco.MjModel,
                  geoms: Sequence[int] | NDArray[np.integer]) -> NDArray[np.intp]:
    """The capsule collision geoms among ``geoms`` (those with a contype or conaffinity bit)."""
    out = [g for g in geoms
           if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
           and (model.geom_contype[g] or model.geom_conaffinity[g])]
    return np.array(out, dtype=np.intp)


@numba.njit((F2, F2, F2, I1, F2_ANY, F1, F1), cache=True)
def disk_clearances_nb(geom_xpos: NDArray[np.float64], geom_xmat: NDArray[np.float64],
                       geom_size: NDArray[np.float64], capsules: NDArray[np.intp],
                       centres: NDArray[np.float64], radii: NDArray[np.float64],
                       heights: NDArray[np.float64]) -> NDArray[np.float64]:
    """Horizontal gap between capsule geoms and each of several vertical disks (cylinders) [m].

    A capsule of radius ρ and half-length ℓ is the segment [a, b] = c ∓ ℓ e_z (centre c, e_z
    its local z axis, the third column of its rotation) grown by ρ. Against a cylinder of
    radius r about the vertical axis through ``centre`` up to height H only the part with
    z ≤ H + ρ can touch: the segment is clipped there (its high end moved down to the
    crossing), and the gap is the horizontal distance from the axis to the clipped segment,
    less ρ and r. The gap to a disk is the smallest over the capsules, +inf when none reaches
    that low; a negative gap means a capsule reaches into the cylinder.

    Args:
        geom_xpos: ``data.geom_xpos`` (ngeom, 3) [m].
        geom_xmat: ``data.geom_xmat`` (ngeom, 9).
        geom_size: ``model.geom_size`` (ngeom, 3): a capsule's ρ and ℓ first [m].
        capsules: Capsule geom ids (c,) (:func:`capsule_geoms`).
        centres: Cylinder axes x, y (n, 2) [m].
        radii: Cylinder radii r (n,) [m].
        heights: Cylinder heights H (n,) [m].

    Returns:
        ``(n,)`` gaps [m].

    Raises:
        ValueError: Mismatched shapes or a geom id outside the geom arrays.
    """
    n = centres.shape[0]
    n_geom = geom_xpos.shape[0]
    if (centres.shape[1] != 2 or radii.shape[0] != n or heights.shape[0] != n
            or geom_xmat.shape != (n_geom, 9) or geom_size.shape[0] != n_geom
            or geom_xpos.shape[1] != 3 or geom_size.shape[1] < 2):
        raise ValueError("disk_clearances_nb: mismatched shapes")
    gaps = np.full(n, np.inf)
    for g in capsules:
        if not 0 <= g < n_geom:
            raise ValueError("disk_clearances_nb: capsule geom id outside the model")
    for j in range(n):
        cx, cy = centres[j, 0], centres[j, 1]
        best = np.inf
        for g in capsules:
            rho, half = geom_size[g, 0], geom_size[g, 1]
            ax, ay, az = geom_xmat[g, 2] * half, geom_xmat[g, 5] * half, geom_xmat[g, 8] * half
            px, py, za = geom_xpos[g, 0] - ax, geom_xpos[g, 1] - ay, geom_xpos[g, 2] - az
            qx, qy, zb = geom_xpos[g, 0] + ax, geom_xpos[g, 1] + ay, geom_xpos[g, 2] + az
            top = heights[j] + rho
            # min(za, zb) ≤ top, a NaN end excluding the capsule as np.minimum would.
            if za != za or zb != zb or not (za <= top or zb <= top):
                continue
            dz = za - zb if abs(za - zb) > 1e-12 else 1.0
            if za > top:
                frac = (za - top) / dz
                px, py = px + (qx - px) * frac, py + (qy - py) * frac
            elif zb > top:
                frac = (zb - top) / -dz
                qx, qy = qx + (px - qx) * frac, qy + (py - qy) * frac
            # Closest point of the horizontal segment [p, q] to the axis.
            dx, dy = qx - px, qy - py
            length_sq = dx * dx + dy * dy
            s = ((cx - px) * dx + (cy - py) * dy) / (length_sq if length_sq > 1e-12 else 1.0)
            if s < 0.0:
                s = 0.0
            elif s > 1.0:
                s = 1.0
            gap = math.hypot(px + s * dx - cx, py + s * dy - cy) - rho - radii[j]
            if gap != gap:  # NaN wins, as in ndarray.min
                best = gap
                break
            if gap < best:
                best = gap
        gaps[j] = best
    return gaps


def disk_clearance(model: mujoco.MjModel, data: mujoco.MjData, geoms: NDArray[np.intp],
                   centre_xy: NDArray[np.float64], radius: float, height: float) -> float:
    """Horizontal gap between the robot's low geometry and a vertical disk (cylinder) [m].

    The cylinder of ``radius`` about ``centre_xy`` up to ``height`` circumscribes a box; a
    negative value means some capsule reaches into it (it may touch the box). One disk of
    :func:`disk_clearances_nb`, which has the geometry.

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
    centre = np.array(centre_xy, dtype=float)[:2].reshape(1, 2)
    return float(disk_clearances_nb(data.geom_xpos, data.geom_xmat, model.geom_size,
                                    np.asarray(geoms, dtype=np.intp), centre,
                                    np.array([radius], dtype=float),
                                    np.array([height], dtype=float))[0])


def wall_clearances(geom_xpos: NDArray[np.float64], geom_xmat: NDArray[np.float64],
                    geom_size: NDArray[np.float64], capsules: NDArray[np.intp],
                    walls: Sequence[SegmentBarrier]) -> NDArray[np.float64]:
    """Horizontal gap between capsule geoms and each wall [m] (metrics only).

    A capsule is the segment [a, b] = c ∓ ℓ e_z grown by ρ (as in :func:`disk_clearances_nb`);
    a wall is taken as the vertical slab over the band within t/2 of its centre line
    (``SegmentBarrier.radius`` = t/2 here), of unbounded height: above a low wall's top the gap
    is understated, never overstated. The gap is the distance between the capsule's
    horizontal projection and the centre line, less ρ and t/2: exact beside the wall, up to
    (√2 − 1) t/2 generous at its square ends.

    Args:
        geom_xpos: ``data.geom_xpos`` (ngeom, 3) [m].
        geom_xmat: ``data.geom_xmat`` (ngeom, 9).
        geom_size: ``model.geom_size`` (ngeom, 3): a capsule's ρ and ℓ first [m].
        capsules: Capsule geom ids (c,) (:func:`capsule_geoms`).
        walls: Each wall's centre line, its radius the half thickness [m].

    Returns:
        ``(n,)`` gaps [m]; negative where a capsule reaches into a wall.
    """
    if not walls:
        return np.zeros(0)
    centres = geom_xpos[capsules, :2]
    axes = geom_xmat[capsules].reshape(-1, 3, 3)[:, :2, 2]  # horizontal part of e_z
    half = geom_size[capsules, 1][:, None]
    rho = geom_size[capsules, 0]
    starts, ends = centres - half * axes, centres + half * axes
    wall_starts = np.array([w.start for w in walls])
    wall_ends = np.array([w.end for w in walls])
    distance = segment_pair_distances(starts, ends, wall_starts, wall_ends)  # (c, n)
    return np.min(distance - rho[:, None], axis=0) - np.array([w.radius for w in walls])
