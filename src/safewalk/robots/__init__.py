"""The robots safewalk can simulate and control, by name.

``ROBOTS[name]`` is a `RobotModel`: it builds the robot's part of a scene and, for a compiled
scene, its `RobotLayout` and its `safewalk.biped.Biped`. Adding a robot is a folder here and one
line in `ROBOTS` (``docs/robots.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from safewalk.robots.base import RobotLayout, RobotModel
from safewalk.robots.cassie import CASSIE

__all__ = ["DEFAULT_ROBOT", "ROBOTS", "RobotLayout", "RobotModel", "robot_model"]

ROBOTS: Mapping[str, RobotModel] = MappingProxyType({CASSIE.name: CASSIE})
DEFAULT_ROBOT = CASSIE.name


def robot_model(name: str) -> RobotModel:
    """The registered robot called ``name``.

    Raises:
        ValueError: For an unknown name, listing the registered ones.
    """
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; expected one of "
                         f"{', '.join(ROBOTS)}") from None
