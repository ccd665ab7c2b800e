"""Scene checks on MuJoCo's ground truth, built on ``safewalk.world.truth``'s public readers.

Forces are world-frame [N] and act ON each box; friction coefficients are the tangential μ
MuJoCo uses per active contact. The floor is the geom named ``FLOOR_GEOM`` unless given.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from safewalk.world.truth import FLOOR_GEOM, contact_forces_on

GeomIds = Sequence[int] | NDArray[np.integer]


def contact_friction_coefficients(model: mujoco.MjModel, data: mujoco.MjData, geoms_a: GeomIds,
                                  geoms_b: GeomIds) -> NDArray[np.float64]:
    """Tangential μ (``contact.friction[0]``) of the active contacts between two geom sets.

    A contact matches when one geom is in ``geoms_a`` and the other in ``geoms_b``, in either
    order: the μ MuJoCo actually uses, after combining the geoms' values (maximum) or taking an
    explicit ``<pair>``'s. Active contacts are those with constraint rows (``efc_address ≥ 0``).
    """
    active = np.flatnonzero(data.contact.efc_address[:data.ncon] >= 0)
    geom1, geom2 = data.contact.geom1[active], data.contact.geom2[active]
    in_a, in_b = np.isin(geom1, geoms_a), np.isin(geom2, geoms_b)
    swapped = np.isin(geom1, geoms_b) & np.isin(geom2, geoms_a)
    return data.contact.friction[active[(in_a & in_b) | swapped], 0].copy()


def _floor(model: mujoco.MjModel, floor_geom: int | None) -> int:
    return model.geom(FLOOR_GEOM).id if floor_geom is None else floor_geom


def foot_box_forces(model: mujoco.MjModel, data: mujoco.MjData, foot_geoms: GeomIds,
                    box_geoms: GeomIds) -> NDArray[np.float64]:
    """Force the feet exert on each box, ``(n_boxes, 3)``: the truth for the estimate f̂."""
    return contact_forces_on(model, data, foot_geoms, box_geoms)


def floor_box_forces(model: mujoco.MjModel, data: mujoco.MjData, box_geoms: GeomIds,
                     floor_geom: int | None = None) -> NDArray[np.float64]:
    """Force the floor exerts on each box, ``(n_boxes, 3)``; ≈ (0, 0, m g) for a box at rest."""
    return contact_forces_on(model, data, [_floor(model, floor_geom)], box_geoms)


def box_floor_friction_coefficients(model: mujoco.MjModel, data: mujoco.MjData, box_geom: int,
                                    floor_geom: int | None = None) -> NDArray[np.float64]:
    """μ of each active contact between one box and the floor, ``(k,)``."""
    return contact_friction_coefficients(model, data, [box_geom], [_floor(model, floor_geom)])


def foot_floor_friction_coefficients(model: mujoco.MjModel, data: mujoco.MjData,
                                     foot_geoms: GeomIds,
                                     floor_geom: int | None = None) -> NDArray[np.float64]:
    """μ of each active contact between the feet and the floor, ``(k,)``."""
    return contact_friction_coefficients(model, data, foot_geoms, [_floor(model, floor_geom)])
