"""Data-driven sizing of the CBF margin ζ (pure numpy).

In the spirit of the paper's reference (Lee et al., data-driven CBF validation): run the closed
loop many times near an obstacle, and measure how far the robot's body reaches beyond the point
the barrier constrains. For a sample with pelvis p, planner state φ, obstacle centre B,
circumscribed radius r and the true horizontal gap c between the robot's low geometry and the
cylinder of radius r about B (negative when it reaches inside), the triangle inequality makes

    d = ‖p − B‖ − r − c        the robot's reach from its pelvis towards the obstacle, and
    D = ‖φ − B‖ − r − c        the reach from the planner state (reach plus tracking lag).

If every sample satisfies D ≤ D*, then ‖φ − B‖ ≥ r + D* implies c ≥ 0: the planner barrier
h = ‖φ − B‖² − (r + D*)² ≥ 0 keeps the body clear. Only samples with the body near the
obstacle (c below ``near``) while the planner approaches it (ḣ ≤ 0, the only states in which the
barrier constrains anything) enter the fit: far away the reach in the direction of the obstacle
is not what decides a touch, and walking away from a box it has passed the robot's trailing leg
reaches back ~0.4 m (Cassie's legs trail its pelvis) toward a box it is leaving, which would
size ζ by a direction the filter never has to guard. Whether that choice is safe is a question
for data: validation runs check the true clearance over whole runs, approach and departure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class MarginFit:
    """Margins found from closed-loop samples.

    Attributes:
        extent: Largest reach d of the body from the pelvis over the near samples [m].
        tracking_margin: Largest D − d = ‖φ − B‖ − ‖p − B‖ over the samples, what the
            planner state adds on top of the body's reach [m].
        n_samples: Near samples used.
        reach_quantiles: d at the 50th, 90th and 99th percentiles [m].
        planner_reach_quantiles: D at the same percentiles [m].
    """

    extent: float
    tracking_margin: float
    n_samples: int
    reach_quantiles: tuple[float, float, float]
    planner_reach_quantiles: tuple[float, float, float]


def fit_margin(pelvis_distance: ArrayLike, planner_distance: ArrayLike, radius: ArrayLike,
               clearance: ArrayLike, approaching: ArrayLike | None = None,
               near: float = 0.25) -> MarginFit:
    """Fit the robot extent d and the tracking margin e from samples (module docstring).

    Args:
        pelvis_distance: ‖p − B‖ per sample [m].
        planner_distance: ‖φ − B‖ per sample [m].
        radius: r per sample (or one value) [m].
        clearance: True gap c of the body to the cylinder per sample [m].
        approaching: Per sample, whether the planner closes in on the obstacle (ḣ ≤ 0);
            None uses every sample.
        near: Only samples with c < near are used [m].

    Returns:
        The fit.

    Raises:
        ValueError: If no sample is near, or the arrays do not match.
    """
    p = np.asarray(pelvis_distance, float)
    phi = np.asarray(planner_distance, float)
    c = np.asarray(clearance, float)
    r = np.broadcast_to(np.asarray(radius, float), p.shape)
    if not (p.shape == phi.shape == c.shape) or p.ndim != 1:
        raise ValueError("pelvis_distance, planner_distance and clearance must be 1-D and "
                         f"of equal length, got {p.shape}, {phi.shape}, {c.shape}")
    mask = np.isfinite(p) & np.isfinite(phi) & np.isfinite(c) & (c < near)
    if approaching is not None:
        approach = np.asarray(approaching, bool)
        if approach.shape != p.shape:
            raise ValueError(f"approaching must match the samples, got {approach.shape}")
        mask &= approach
    if not np.any(mask):
        raise ValueError(f"no sample has the body within near={near} m of an obstacle while "
                         "approaching it")
    reach = p[mask] - r[mask] - c[mask]
    planner_reach = phi[mask] - r[mask] - c[mask]
    return MarginFit(
        extent=float(reach.max()),
        # D − d = ‖φ − B‖ − ‖p − B‖: how much farther from the obstacle the planner may be
        # than the pelvis, sample by sample.
        tracking_margin=max(float((planner_reach - reach).max()), 0.0),
        n_samples=int(mask.sum()),
        reach_quantiles=_quantiles(reach),
        planner_reach_quantiles=_quantiles(planner_reach),
    )


def _quantiles(x: NDArray[np.float64]) -> tuple[float, float, float]:
    """``x`` at the 50th, 90th and 99th percentiles."""
    q50, q90, q99 = (float(q) for q in np.quantile(x, (0.5, 0.9, 0.99)))
    return q50, q90, q99
