"""Scene building with ``mujoco.MjSpec``: a robot of ``safewalk.robots``, the floor, boxes.

The robot's part (the unmodified model with the sensors its controller needs) comes from its
registry entry. Added here: an elliptic friction cone (the set μ holds in every direction,
``docs/design.md`` §3), free boxes from the scenario with their own box–floor
friction, the keyframe grown by the boxes' free joints, and offscreen buffer sizes for video.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from safewalk.biped import Biped
from safewalk.geometry import yaw_quat
from safewalk.robots import DEFAULT_ROBOT, RobotLayout, RobotModel, robot_model
from safewalk.robots.servos import make_pd_servos
from safewalk.scenario import Obstacle, Wall

OFFSCREEN_SIZE = (1280, 720)
FLOOR_HEIGHT = 0.0
"""Height of the (flat) floor [m]."""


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

    @classmethod
    def from_obstacle(cls, obstacle: Obstacle) -> BoxSpec:
        """The box of a scenario obstacle."""
        return cls(obstacle.name, obstacle.position, obstacle.yaw, obstacle.size,
                   obstacle.mass_kg, obstacle.friction)


@dataclass
class Scene:
    """A compiled scene and the facts the world and the runner need about it.

    Attributes:
        model: The compiled model.
        robot: The robot's registry entry.
        layout: Where the robot is in ``model``.
        box_bodies: Body id of each box, in scenario order.
        box_names: Name of each box.
        floor_height: Height of the floor [m].
    """

    model: mujoco.MjModel
    robot: RobotModel
    layout: RobotLayout
    box_bodies: tuple[int, ...]
    box_names: tuple[str, ...]
    floor_height: float = FLOOR_HEIGHT

    def biped(self) -> Biped:
        """A fresh controller-side view of the robot."""
        return self.robot.biped(self.model)

    def home_qpos(self, start: Sequence[float], yaw: float) -> np.ndarray:
        """The home keyframe moved to ``start`` (pelvis x, y [m]) and turned by ``yaw``."""
        qpos = self.model.key_qpos[self.layout.home_key].copy()
        # The boxes' free joints follow the robot's in qpos; keep them where the model put them.
        qpos[len(qpos) - 7 * len(self.box_bodies):] = self.model.qpos0[
            len(qpos) - 7 * len(self.box_bodies):]
        qpos[0:2] = start
        qpos[3:7] = yaw_quat(yaw)
        return qpos


def build_scene(boxes: Sequence[BoxSpec] = (), timestep: float = 0.0005,
                robot: str = DEFAULT_ROBOT, walls: Sequence[Wall] = ()) -> Scene:
    """Compile a scene: the robot on the floor, the boxes and the walls.

    Args:
        boxes: Free boxes to add.
        timestep: Simulation step [s].
        robot: Name of the robot in ``safewalk.robots.ROBOTS``.
        walls: Static walls to add.

    Returns:
        The compiled scene.
    """
    entry = robot_model(robot)
    spec = entry.scene_spec()
    # The joint PD runs inside the motors' actuators (safewalk.robots.servos).
    make_pd_servos(spec)
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth, spec.visual.global_.offheight = OFFSCREEN_SIZE
    # The keyframe must grow with the boxes' free joints: drop it and re-add it below.
    home = spec.key(entry.home_keyframe)
    home_qpos = np.array(home.qpos)
    spec.delete(home)
    for box in boxes:
        _add_box(spec, box, entry.obstacle_bits)
    for wall in walls:
        _add_wall(spec, wall, boxes, entry.obstacle_bits)
    qpos = np.concatenate([home_qpos] + [
        np.array([*b.position, b.size[2] / 2, *yaw_quat(b.yaw)])
        for b in boxes
    ])
    spec.add_key(name=entry.home_keyframe, qpos=qpos)
    model = spec.compile()
    box_bodies = tuple(model.body(f"box-{b.name}").id for b in boxes)
    return Scene(model, entry, entry.layout(model), box_bodies, tuple(b.name for b in boxes))


def _add_box(spec: mujoco.MjSpec, box: BoxSpec, collision_bits: int) -> None:
    """A free box meeting the floor and the robot (``collision_bits``).

    Its floor contact gets the box's own μ through an explicit pair.
    """
    body = spec.worldbody.add_body(name=f"box-{box.name}",
                                   pos=[*box.position, box.size[2] / 2],
                                   quat=yaw_quat(box.yaw))
    body.add_freejoint(name=f"box-{box.name}")
    half = np.asarray(box.size) / 2
    body.add_geom(name=f"box-{box.name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
                  mass=box.mass_kg, contype=collision_bits, conaffinity=collision_bits,
                  condim=3, friction=[1.0, 0.005, 0.0001], rgba=[0.75, 0.55, 0.3, 1.0],
                  solref=[0.005, 1.0])
    # Contact friction is the max of the two geoms' values, so without a pair the box would
    # slide at the floor's μ = 1. The pair sets the box–floor μ and needs its own solref.
    spec.add_pair(name=f"floor-{box.name}", geomname1="floor", geomname2=f"box-{box.name}",
                  condim=3, friction=[box.friction, box.friction, 0.005, 0.0001, 0.0001],
                  solref=[0.005, 1.0])


def _add_wall(spec: mujoco.MjSpec, wall: Wall, boxes: Sequence[BoxSpec],
              collision_bits: int) -> None:
    """A static wall (a box geom of the world body) meeting the robot and the boxes.

    A box sliding along it meets it with the box's own μ (an explicit pair, as on the floor):
    without one the contact would take the box geom's μ = 1.
    """
    half = np.array(wall.size) / 2
    spec.worldbody.add_geom(name=f"wall-{wall.name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=half, pos=[*wall.position, half[2]], quat=yaw_quat(wall.yaw),
                            contype=collision_bits, conaffinity=collision_bits, condim=3,
                            rgba=[0.55, 0.6, 0.65, 1.0])
    for box in boxes:
        spec.add_pair(name=f"wall-{wall.name}-{box.name}", geomname1=f"wall-{wall.name}",
                      geomname2=f"box-{box.name}", condim=3,
                      friction=[box.friction, box.friction, 0.005, 0.0001, 0.0001],
                      solref=[0.005, 1.0])
