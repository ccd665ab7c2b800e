"""What a control tick hands its observers: one record per tick and the controller's make-up.

The runner, ``compare`` and the viewer read these and nothing else of the controller: the
stages' messages of the tick, gathered into a `TickRecord` (named tuples, cheap to build every
tick), and a `Composition` that says which stages the controller was built with.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.behaviour.command import VelocityCommand
from safewalk.config import DobConfig
from safewalk.estimation.interaction import InteractionSnapshot
from safewalk.gait.stepping import StepPlan
from safewalk.wbc.whole_body import JointTargets


class GaitSnapshot(NamedTuple):
    """The gait at the end of a tick.

    Attributes:
        mode: ``"shift"``, ``"walk"`` or ``"stand"`` (``GaitState.mode``).
        stance: Stance leg (0 left, 1 right); meaningful in ``"walk"``.
        step_count: Steps completed.
        last_step: The last realised pivot-to-pivot step, heading frame (2,) [m].
        last_pivot: Pivot of the foot that landed last, world (2,) [m], or None.
        swing_target: Landing target of the swing foot, world (2,) [m], or None.
    """

    mode: str
    stance: int
    step_count: int
    last_step: NDArray[np.float64]
    last_pivot: NDArray[np.float64] | None
    swing_target: NDArray[np.float64] | None


class TickRecord(NamedTuple):
    """Everything one control tick decided.

    Attributes:
        t: Time of the tick [s].
        heading: The heading the tick walked with [rad].
        gait: The gait state.
        com: COM position, world (3,) [m].
        command: The behaviour's command.
        step: The stepping law's step of the current swing (None in double support).
        targets: What the joint PD tracks until the next tick.
        interaction: The force estimates, with probing (None without).
        dob_estimate: The observers' step-equivalent disturbance estimate d̂ per plane
            (sagittal, lateral) [m], None without observers.
        probing: Whether probing is under way.
        probe_done_s: When probing ended [s], or None.
    """

    t: float
    heading: float
    gait: GaitSnapshot
    com: NDArray[np.float64]
    command: VelocityCommand
    step: StepPlan | None
    targets: JointTargets
    interaction: InteractionSnapshot | None
    dob_estimate: tuple[float, float] | None
    probing: bool
    probe_done_s: float | None


class Composition(NamedTuple):
    """Which stages a controller was built with (constant over an episode).

    Attributes:
        probing: The robot probes the boxes and estimates their masses.
        safety_filter: Name of the CBF safety filter, or None without the safety planner.
        planner_margins: ζ_i of each box's barrier in the safety planner [m²], or None.
        dob: The observers' configuration, or None without observers.
        control_hz: Rate of the control tick [Hz].
        pd_hz: Rate of the joint PD [Hz].
        behaviour_hz: Rate of the behaviour (navigation, probing, box perception) [Hz].
        safety_hz: Rate of the safety planner [Hz], or None without it.
    """

    probing: bool
    safety_filter: str | None
    planner_margins: tuple[float, ...] | None
    dob: DobConfig | None
    control_hz: float
    pd_hz: float
    behaviour_hz: float
    safety_hz: float | None
