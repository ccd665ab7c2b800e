"""Safety filters: tiny QPs that minimally modify a desired planner input u^d ∈ ℝ² [m/s²].

* `PaperFilter` (``"paper"``): the paper's hierarchical CBF-QP exactly as printed, a weighted
  least squares between u^d and the secondary's intermediate input.
* `LexicographicFilter` (``"lexicographic"``): strict priorities for N levels.
* `HardFilter` (``"hard"``): every condition hard in one QP, the non-hierarchical baseline
  that stalls on an infeasible path.

The contract every filter keeps (input bounds, the brake fallback, the result) is
`safewalk.safety.filters.base`. `FILTERS` is the one list of them: the planner builds the
configured filter from it and the configuration checks ``controller.safety.filter`` against it.
To add a filter, subclass `SafetyFilter` in a module of this package and add the class here;
``tests/test_filter_contract.py`` then checks it with the others.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from safewalk.safety.filters.base import Constraint, FilterResult, Level, SafetyFilter, Vector
from safewalk.safety.filters.hard import HardFilter
from safewalk.safety.filters.lexicographic import LexicographicFilter
from safewalk.safety.filters.paper import PaperFilter

__all__ = [
    "FILTERS",
    "Constraint",
    "FilterResult",
    "HardFilter",
    "Level",
    "LexicographicFilter",
    "PaperFilter",
    "SafetyFilter",
    "Vector",
]

FILTERS: Mapping[str, type[SafetyFilter]] = MappingProxyType(
    {cls.name: cls for cls in (PaperFilter, LexicographicFilter, HardFilter)}
)
"""Filter name (``controller.safety.filter``) → class, the shipped default first."""
