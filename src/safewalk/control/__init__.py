"""The walking controller: a composer of stages and the record its observers read.

``walking`` schedules the stages, ``factory`` wires them for a scenario and a method, ``record``
holds the per-tick record.
"""

from safewalk.control.factory import build_controller
from safewalk.control.record import Composition, GaitSnapshot, TickRecord
from safewalk.control.walking import WalkingController

__all__ = ["Composition", "GaitSnapshot", "TickRecord", "WalkingController", "build_controller"]
