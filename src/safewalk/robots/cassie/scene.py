"""Cassie's part of a scene: the Menagerie model plus what the controller needs of it.

The robot model is loaded unmodified (springs, loop closures, masses and limits kept). Added to
it: a thin touch sensor under each line foot (the controller's touchdown signal, as a real foot
switch) and a dense constraint Jacobian (`CassieBiped` reads the loop-closure rows from
``efc_J``).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from safewalk.robots.cassie.constants import FOOT_RADIUS, HOME_KEYFRAME, LEG_NAMES
from safewalk.robots.cassie.index import CassieIndex
from safewalk.robots.cassie.model import cassie_scene_spec

Vector = tuple[float, ...]


def cassie_spec() -> mujoco.MjSpec:
    """The Menagerie Cassie scene with foot touch sensors and a dense constraint Jacobian."""
    spec = cassie_scene_spec()
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    _add_touch_sensors(spec)
    return spec


def _add_touch_sensors(spec: mujoco.MjSpec) -> None:
    """A thin box site under each foot capsule and a touch sensor on it (`_sole_sites`)."""
    for side, pos, quat, size in _sole_sites():
        body = spec.body(f"{side}-foot")
        body.add_site(name=f"{side}-foot-sole", type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=pos, quat=quat, size=size, group=4)
        spec.add_sensor(name=f"{side}-foot-touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{side}-foot-sole")


@functools.cache
def _sole_sites() -> tuple[tuple[str, Vector, Vector, Vector], ...]:
    """Each foot's sole site: (side, position, quaternion, half sizes) in the foot body's frame.

    The site is a slab below the capsule's axis in the foot frame (the "down" direction of the
    foot at home), so floor contacts at the sole count and a box pushed by the front of the
    foot does not. Computed once per process from the model at its home keyframe (a compile
    that every scene would otherwise repeat).
    """
    model = cassie_scene_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(HOME_KEYFRAME).id)
    mujoco.mj_kinematics(model, data)
    index = CassieIndex(model)
    sites = []
    for side, leg in zip(LEG_NAMES, index.legs, strict=True):
        body_rot = data.xmat[leg.foot_body].reshape(3, 3)
        geom_rot = data.geom_xmat[leg.foot_geom].reshape(3, 3)
        axis = body_rot.T @ geom_rot[:, 2]  # capsule axis in the foot body frame
        down = body_rot.T @ np.array([0.0, 0.0, -1.0])
        down -= axis * (down @ axis)
        down /= np.linalg.norm(down)
        frame = np.column_stack((down, np.cross(axis, down), axis))
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, frame.flatten())
        centre = model.geom_pos[leg.foot_geom] + FOOT_RADIUS * down
        half_length = float(model.geom_size[leg.foot_geom][1]) + FOOT_RADIUS
        sites.append((side, tuple(centre.tolist()), tuple(quat.tolist()),
                      (0.012, 0.022, half_length)))
    return tuple(sites)
