"""`HardFilter`: every condition hard in one QP, the non-hierarchical baseline.

It stalls on an infeasible path: when the obstacles cannot all be kept clear, it brakes.
"""

from __future__ import annotations

from collections.abc import Sequence

from safewalk.safety.filters.base import FilterResult, SafetyFilter


class HardFilter(SafetyFilter):
    """All conditions hard: u* = argmin ‖u − u^d‖² s.t. aᵀu ≥ b for every level, |u| ≤ u_max.

    One DAQP solve (``exit_flags == (flag,)``); if it is infeasible, the brake fallback.

    Args:
        u_max: Per-axis input bound [m/s²], scalar or shape (2,), > 0.
        k_brake: Fallback brake gain [1/s], > 0.
        tol: Tolerance on condition residuals for activity and relaxation reports [m²/s²].
    """

    name = "hard"

    def levels(self, order: Sequence[int]) -> list[list[int]]:
        """One level with every obstacle (there is no hierarchy to rank them in)."""
        order = list(order)
        return [order] if order else []

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        u, flag = self._solve_rows(self._eye, len(self._rows))
        if flag < 1:
            return self._fallback(vel, spans, (flag,), "conditions infeasible with the bounds")
        u0, u1 = u.tolist()
        return self._result(u0, u1, spans, (flag,), None)
