"""Mass estimates from the first n samples of a contact window, the paper's Figure 5.

The paper reports each estimator's mass after 1000, 2000 and 3000 contact samples; this
re-runs an estimator of :data:`safewalk.estimation.mass.ESTIMATORS` on the head of a window
for each requested count.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

from safewalk.estimation.mass import MassEstimate, estimate_from_samples
from safewalk.estimation.samples import ContactWindow

__all__ = ["Subsample", "subsample_counts"]


class Subsample(NamedTuple):
    """An estimate from the first samples of a window (paper Fig. 5)."""

    requested: int
    """Samples asked for."""
    used: int
    """Samples available and used: ``min(requested, len(window))``."""
    estimate: MassEstimate
    """The estimate from those samples."""


def subsample_counts(
    window: ContactWindow,
    mu: float,
    counts: Sequence[int] = (1000, 2000, 3000),
    method: str = "batch",
    **options: Any,
) -> tuple[Subsample, ...]:
    """Estimates from the first ``n`` samples of a window, for each ``n`` in ``counts``.

    The paper's Fig. 5 reports the mass after 1000, 2000 and 3000 samples; a contact that
    gave fewer samples is estimated from all it gave (``used < requested``). The counts are
    raw window samples, whatever share of them is sliding.

    Args:
        window: The samples.
        mu: Box-floor Coulomb coefficient.
        counts: Sample counts (each >= 1).
        method: Estimator, as in :func:`estimate_from_samples`.
        **options: Forwarded to :func:`estimate_from_samples`.

    Returns:
        One :class:`Subsample` per entry of ``counts``, in order.

    Raises:
        ValueError: On a count below 1, or as :func:`estimate_from_samples`.
    """
    results = []
    for requested in counts:
        if requested < 1:
            raise ValueError(f"counts must be >= 1, got {requested}")
        used = min(int(requested), len(window))
        est = estimate_from_samples(window.head(used), mu, method, **options)
        results.append(Subsample(int(requested), used, est))
    return tuple(results)
