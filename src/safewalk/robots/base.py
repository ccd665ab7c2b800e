"""What the world and the runner need of a robot, and the registry entry that provides it.

A robot in ``safewalk.robots`` is a `RobotModel`: it gives the scene its robot (an ``MjSpec``
with the robot, the floor and the robot's own sensors), says how obstacles must collide to meet
it, and, for a compiled scene, its `RobotLayout` (the model facts the world and the runner use:
which bodies and geoms are the robot, its feet, its keyframe) and its `safewalk.biped.Biped`
(what the controller sees).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from safewalk.biped import Biped


@dataclass(frozen=True, eq=False)
class RobotLayout:
    """Where the robot is in a compiled scene.

    Attributes:
        pelvis_body: Body id of the floating base.
        robot_bodies: Body ids of the robot (the base's subtree).
        robot_geoms: Geom ids of the robot.
        foot_geoms: Geom id of each foot, (left, right): the only robot geoms allowed on the
            floor.
        robot_nv: The robot's dofs, the first ``robot_nv`` of the scene.
        home_key: Keyframe id of the robot's standing start pose.
        torque_max: Joint-side torque limit of each motor (nu,) [N·m].
    """

    pelvis_body: int
    robot_bodies: frozenset[int]
    robot_geoms: NDArray[np.int64]
    foot_geoms: NDArray[np.int64]
    robot_nv: int
    home_key: int
    torque_max: NDArray[np.float64]


class RobotModel(Protocol):
    """A robot of the registry.

    Attributes:
        name: Registry name.
        home_keyframe: Name of the standing start keyframe.
        obstacle_bits: Collision bits (contype = conaffinity) an obstacle needs to meet the
            floor and every part of the robot.
    """

    name: str
    home_keyframe: str
    obstacle_bits: int

    def scene_spec(self) -> mujoco.MjSpec:
        """The robot on the floor, with its sensors and the options its `Biped` needs."""

    def layout(self, model: mujoco.MjModel) -> RobotLayout:
        """The robot's place in a scene compiled from `scene_spec` plus obstacles."""

    def biped(self, model: mujoco.MjModel) -> Biped:
        """A fresh controller-side view of the robot in ``model``."""
