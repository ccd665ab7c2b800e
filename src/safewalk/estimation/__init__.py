"""Estimation: contact forces from the robot's model, box masses from them, the priority order.

MuJoCo-free (numpy, scipy, numba). Modules: :mod:`~.interaction` (the controller's input
stage), :mod:`~.online` (the online estimator), :mod:`~.force` (contact detection and
interaction forces), :mod:`~.samples` (a box's contact window), :mod:`~.mass` (the mass
estimators, ``ESTIMATORS``), :mod:`~.subsample` (estimates from sample subsets) and
:mod:`~.priority` (the obstacle order by mass).
"""

from safewalk.estimation.force import (
    ContactDetector,
    WindowRecorder,
    blend,
    centroidal_interaction_force,
)
from safewalk.estimation.interaction import (
    InteractionReport,
    InteractionSensing,
    InteractionSnapshot,
)
from safewalk.estimation.mass import (
    BEST_ESTIMATOR,
    ESTIMATORS,
    MassEstimate,
    WindowEstimator,
    batch_estimate,
    estimate_from_samples,
    impulse_momentum_estimate,
    paper_estimate,
    static_lower_bound,
)
from safewalk.estimation.online import (
    BoxEstimates,
    DerivativeFilter,
    OnlineEstimator,
    RobotSignals,
    contact_force_from_residual,
)
from safewalk.estimation.priority import PriorityOrder
from safewalk.estimation.samples import ContactWindow, smooth
from safewalk.estimation.subsample import Subsample, subsample_counts

__all__ = [
    "BEST_ESTIMATOR",
    "ESTIMATORS",
    "BoxEstimates",
    "ContactDetector",
    "ContactWindow",
    "DerivativeFilter",
    "InteractionReport",
    "InteractionSensing",
    "InteractionSnapshot",
    "MassEstimate",
    "OnlineEstimator",
    "PriorityOrder",
    "RobotSignals",
    "Subsample",
    "WindowEstimator",
    "WindowRecorder",
    "batch_estimate",
    "blend",
    "centroidal_interaction_force",
    "contact_force_from_residual",
    "estimate_from_samples",
    "impulse_momentum_estimate",
    "paper_estimate",
    "smooth",
    "static_lower_bound",
    "subsample_counts",
]
