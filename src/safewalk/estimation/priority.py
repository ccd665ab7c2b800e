"""Priority order of obstacles from their estimated masses (``docs/design.md`` §4.7).

The safety filter protects the highest-priority obstacle strictly and may relax the lower
ones. An obstacle whose mass is not yet known could be anything, so it stays at the highest
priority; estimated obstacles follow, heavier first (a heavy box cannot be pushed aside).

Mass estimates are noisy and a swap of priorities changes which barrier the filter may
violate, so estimated obstacles swap only on clear evidence: an obstacle moves ahead of the
one just above it only when its mass exceeds that one's by a relative ``margin``
(``m_challenger > (1 + margin) m_incumbent``). Obstacles are opaque hashable ids (the
controller's indices); their names are never read.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Generic, TypeVar

from safewalk.estimation.mass import MassEstimate

__all__ = ["PriorityOrder"]

Id = TypeVar("Id", bound=Hashable)
"""The type of the obstacle ids an order ranks (box indices, names)."""


class PriorityOrder(Generic[Id]):
    """Obstacle priority order, highest first, with hysteresis on estimated masses.

    Rules applied by :meth:`update`:

    1. Obstacles without a known mass come first, in the order they already had (unknown
       obstacles seen for the first time follow, in the iteration order of the mapping).
    2. Estimated obstacles follow. Those already ranked as estimated keep their relative
       order; an obstacle estimated for the first time has no incumbency and is inserted
       before the first estimated obstacle lighter than it (ties: after).
    3. Adjacent estimated obstacles swap while the lower one is heavier than the upper one by
       more than the margin. Each swap removes one pair ordered against that (transitive)
       relation, so this ends, and the result does not depend on the mapping's order except
       through the tie rule of 1 and 2.

    Args:
        margin: Relative mass margin (>= 0) a challenger needs to overtake an incumbent.
    """

    def __init__(self, margin: float = 0.2) -> None:
        if not margin >= 0.0:
            raise ValueError(f"margin must be >= 0, got {margin!r}")
        self._margin = float(margin)
        self._order: tuple[Id, ...] = ()
        self._known: frozenset[Id] = frozenset()

    @property
    def margin(self) -> float:
        """Relative margin a challenger's mass must exceed an incumbent's by."""
        return self._margin

    @property
    def order(self) -> tuple[Id, ...]:
        """Obstacle ids, highest priority first, as of the last :meth:`update`."""
        return self._order

    def update(self, estimates: Mapping[Id, MassEstimate]) -> tuple[Id, ...]:
        """Re-rank the obstacles given their current estimates.

        Args:
            estimates: The current estimate of EVERY obstacle to rank; ids absent from it
                are dropped from the order.

        Returns:
            The new order, highest priority first (also available as :attr:`order`).
        """
        previous = [i for i in self._order if i in estimates]
        new = [i for i in estimates if i not in self._order]

        unknown = [i for i in previous + new if not estimates[i].known]
        masses = {i: float(e.mass_kg) for i, e in estimates.items() if e.mass_kg is not None}
        known = [i for i in previous if i in masses and i in self._known]
        # Stable sort: equal masses keep their order of arrival.
        newcomers = sorted((i for i in masses if i not in known), key=lambda i: -masses[i])
        for i in newcomers:
            pos = next((k for k, j in enumerate(known) if masses[j] < masses[i]), len(known))
            known.insert(pos, i)

        swapped = True
        while swapped:
            swapped = False
            for k in range(len(known) - 1):
                upper, lower = known[k], known[k + 1]
                if masses[lower] > (1.0 + self._margin) * masses[upper]:
                    known[k], known[k + 1] = lower, upper
                    swapped = True

        self._order = (*unknown, *known)
        self._known = frozenset(masses)
        return self._order
