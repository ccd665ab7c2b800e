"""MuJoCo Menagerie's Cassie: its constants, index maps, scene part and `CassieBiped`."""

from __future__ import annotations

import mujoco

from safewalk.robots.base import RobotLayout
from safewalk.robots.cassie.biped import CassieBiped
from safewalk.robots.cassie.constants import HOME_KEYFRAME, OBSTACLE_BITS
from safewalk.robots.cassie.index import CassieIndex
from safewalk.robots.cassie.model import ModelNotFoundError
from safewalk.robots.cassie.scene import cassie_spec

__all__ = ["CASSIE", "CassieBiped", "CassieIndex", "CassieRobot", "ModelNotFoundError"]


class CassieRobot:
    """The registry entry of Cassie (a `safewalk.robots.base.RobotModel`)."""

    name = "cassie"
    home_keyframe = HOME_KEYFRAME
    obstacle_bits = OBSTACLE_BITS

    def scene_spec(self) -> mujoco.MjSpec:
        """Cassie on the floor, with foot touch sensors and a dense constraint Jacobian."""
        return cassie_spec()

    def layout(self, model: mujoco.MjModel) -> RobotLayout:
        """Cassie's bodies, geoms, feet and keyframe in ``model``."""
        return CassieIndex(model).layout

    def biped(self, model: mujoco.MjModel) -> CassieBiped:
        """A fresh `CassieBiped` of ``model`` (solves the rigid tarsus map, ~0.1 s)."""
        return CassieBiped(model)


CASSIE = CassieRobot()
