"""Gait: the H-LIP step-to-step model and stepping law, its observers, step timing, swing paths.

MuJoCo-free (numpy and scipy). Modules: :mod:`~.hlip` (the model, orbits, gains),
:mod:`~.stepping` (the stepping law), :mod:`~.dob` (its disturbance observers),
:mod:`~.scheduler` (shift, step timing, touchdown, swing reference) and :mod:`~.swing` (the
swing-foot curves).
"""

from safewalk.gait.dob import (
    QFilter,
    StateDob,
    StepObserver,
    VelocityDob,
    VelocityInverse,
    make_observer,
)
from safewalk.gait.hlip import (
    HlipModel,
    StepPlanner,
    deadbeat_gain,
    lip_flow,
    lqr_gain,
    mid_stance_offset,
    p1_orbit,
    p2_orbit,
    predict_preimpact,
    spectral_radius,
)
from safewalk.gait.scheduler import (
    GaitScheduler,
    GaitState,
    KickRequest,
    ShiftReference,
    SwingReference,
)
from safewalk.gait.stepping import Preimpact, SteppingLaw, StepPlan
from safewalk.gait.swing import SwingTrajectory, bezier_to_power, poke_profile

__all__ = [
    "GaitScheduler",
    "GaitState",
    "HlipModel",
    "KickRequest",
    "Preimpact",
    "QFilter",
    "ShiftReference",
    "StateDob",
    "StepObserver",
    "StepPlan",
    "StepPlanner",
    "SteppingLaw",
    "SwingReference",
    "SwingTrajectory",
    "VelocityDob",
    "VelocityInverse",
    "bezier_to_power",
    "deadbeat_gain",
    "lip_flow",
    "lqr_gain",
    "make_observer",
    "mid_stance_offset",
    "p1_orbit",
    "p2_orbit",
    "poke_profile",
    "predict_preimpact",
    "spectral_radius",
]
