"""Where to walk: goal navigation, probing of unknown boxes and the safety planner's schedule.

All MuJoCo-free; ``command.Behaviour`` turns them into one velocity command per control tick.
"""

from safewalk.behaviour.command import REST, Behaviour, Perceive, VelocityCommand
from safewalk.behaviour.navigation import Navigator
from safewalk.behaviour.probe import ProbePlanner, ProbeTarget

__all__ = ["REST", "Behaviour", "Navigator", "Perceive", "ProbePlanner", "ProbeTarget",
           "VelocityCommand"]
