"""Scene building with ``mujoco.MjSpec``: Cassie, floor, foot touch sensors, boxes, camera.

The robot model is loaded unmodified (springs, loop closures, masses and limits kept). Added to
it: an elliptic friction cone (the set μ holds in every direction, DESIGN.md 2), a thin touch
sensor under each line foot (the controller's touchdown signal, as a real foot switch), free
boxes from the scenario with their own box–floor friction, and offscreen buffer sizes for video.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from safewalk.robot.cassie import FOOT_RADIUS, LEGS, CassieIndex
from safewalk.robot.model import cassie_scene_spec

# Collision bits: the floor uses contype = conaffinity = 1, the left leg 2/4, the right leg
# 4/2 (legs never collide with each other). A box meets all of them.
BOX_CONTYPE = 1 | 2 | 4
BOX_CONAFFINITY = 1 | 2 | 4
OFFSCREEN_SIZE = (1280, 720)


@dataclass(frozen=True)
class BoxSpec:
    """A free rigid box resting on the floor (ground truth; the controller never sees mass).

    Attributes:
        name: Label for people and results.
        position: Centre x, y [m].
        yaw: Rotation about z [rad].
        size: Full edge lengths [m].
        mass_kg: Mass [kg].
        friction: Box–floor Coulomb coefficient μ.
    """

    name: str
    position: tuple[float, float]
    yaw: float
    size: tuple[float, float, float]
    mass_kg: float
    friction: float


@dataclass
class Scene:
    """A compiled scene and the facts the runner needs about it."""

    model: mujoco.MjModel
    index: CassieIndex
    box_bodies: tuple[int, ...]
    box_names: tuple[str, ...]
    touch_sensors: tuple[int, int]  # sensordata address per foot

    def home_qpos(self, start: Sequence[float], yaw: float) -> np.ndarray:
        """The ``home`` keyframe moved to ``start`` (pelvis x, y [m]) and turned by ``yaw``."""
        qpos = self.model.key_qpos[self.index.home_key].copy()
        # The boxes' free joints follow the robot's in qpos; keep them where the model put them.
        qpos[len(qpos) - 7 * len(self.box_bodies):] = self.model.qpos0[
            len(qpos) - 7 * len(self.box_bodies):]
        qpos[0:2] = start
        qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        return qpos


def build_scene(boxes: Sequence[BoxSpec] = (), timestep: float = 0.0005) -> Scene:
    """Compile the Cassie scene.

    Args:
        boxes: Free boxes to add.
        timestep: Simulation step [s].

    Returns:
        The compiled scene.
    """
    spec = cassie_scene_spec()
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    # Dense constraint Jacobian: the controller reads the loop-closure rows from efc_J.
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    spec.visual.global_.offwidth, spec.visual.global_.offheight = OFFSCREEN_SIZE
    _add_touch_sensors(spec)
    # The keyframe must grow with the boxes' free joints: drop it and re-add it below.
    home = spec.keys[0]
    home_qpos = np.array(home.qpos)
    spec.delete(home)
    for box in boxes:
        _add_box(spec, box)
    qpos = np.concatenate([home_qpos] + [
        np.array([*b.position, b.size[2] / 2, np.cos(b.yaw / 2), 0.0, 0.0, np.sin(b.yaw / 2)])
        for b in boxes
    ])
    spec.add_key(name="home", qpos=qpos)
    model = spec.compile()
    index = CassieIndex(model)
    box_bodies = tuple(model.body(f"box-{b.name}").id for b in boxes)
    touch = tuple(int(model.sensor_adr[model.sensor(f"{side}-foot-touch").id]) for side in LEGS)
    return Scene(model, index, box_bodies, tuple(b.name for b in boxes), (touch[0], touch[1]))


def _add_touch_sensors(spec: mujoco.MjSpec) -> None:
    """A thin box site under each foot capsule and a touch sensor on it.

    The site is a slab below the capsule's axis in the foot frame (the "down" direction of the
    foot at home), so floor contacts at the sole count and a box pushed by the front of the
    foot does not.
    """
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_kinematics(model, data)
    index = CassieIndex(model)
    for side, leg in zip(LEGS, index.legs, strict=True):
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
        half_length = model.geom_size[leg.foot_geom][1] + FOOT_RADIUS
        body = spec.body(f"{side}-foot")
        body.add_site(name=f"{side}-foot-sole", type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=centre, quat=quat, size=[0.012, 0.022, half_length],
                      group=4)
        spec.add_sensor(name=f"{side}-foot-touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{side}-foot-sole")


def _add_box(spec: mujoco.MjSpec, box: BoxSpec) -> None:
    """A free box; its floor contact gets the box's own μ through an explicit pair."""
    body = spec.worldbody.add_body(name=f"box-{box.name}",
                                   pos=[*box.position, box.size[2] / 2],
                                   quat=[np.cos(box.yaw / 2), 0.0, 0.0, np.sin(box.yaw / 2)])
    body.add_freejoint(name=f"box-{box.name}")
    half = np.asarray(box.size) / 2
    body.add_geom(name=f"box-{box.name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
                  mass=box.mass_kg, contype=BOX_CONTYPE, conaffinity=BOX_CONAFFINITY,
                  condim=3, friction=[1.0, 0.005, 0.0001], rgba=[0.75, 0.55, 0.3, 1.0],
                  solref=[0.005, 1.0])
    # Contact friction is the max of the two geoms' values, so without a pair the box would
    # slide at the floor's μ = 1. The pair sets the box–floor μ and needs its own solref.
    spec.add_pair(name=f"floor-{box.name}", geomname1="floor", geomname2=f"box-{box.name}",
                  condim=3, friction=[box.friction, box.friction, 0.005, 0.0001, 0.0001],
                  solref=[0.005, 1.0])
