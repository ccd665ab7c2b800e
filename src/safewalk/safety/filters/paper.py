"""`PaperFilter`: the paper's hierarchical CBF-QP exactly as printed.

Lee, Dai, Kim, Ames, arXiv:2409.10274, section 3.2 (eqs. HCBF-QP and the intermediate input
u^i): a weighted least squares between u^d and the secondary level's intermediate input.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import daqp
import numpy as np
from numpy.typing import ArrayLike

from safewalk.safety.filters.base import FilterResult, FilterSettings, Level, SafetyFilter


class PaperFilter(SafetyFilter):
    """The paper's hierarchical CBF-QP as printed (section 3.2), for one or two levels.

    Stage 1 (intermediate input), the secondary level only, with the bounds:

        u^i = argmin_{|u| ≤ u_max} ‖u^d − u‖²   s.t.  A₂u ≥ b₂.

    Stage 2, the primary hard:

        u* = argmin_{|u| ≤ u_max} ‖u^d − u‖² + W‖δ‖²   s.t.  A₁u ≥ b₁,   δ = A₂(u − u^i),

    i.e. δ is the change of the secondary condition's left-hand side (ψ̇₂ + k₂ψ₂ for the
    exponential CBF) from its value at u^i. Eliminating δ leaves the QP
    H = I + W A₂ᵀA₂, f = −(u^d + W A₂ᵀA₂ u^i). With several conditions in a level, δ is a
    vector and W‖δ‖² its squared norm (the paper has one obstacle per level).

    This is a weighted least squares, not a strict priority (``docs/design.md`` §4.4): the
    secondary may be violated when it need not be, motion along ∇h₂ is penalised even when h₂
    is far and inactive, and since a₂ = 2(φ − B₂) the effective weight W‖a₂‖² grows with
    distance².

    The paper does not say what u^i is when the secondary is infeasible with the bounds; here
    stage 1 is then re-solved without the bounds (only A₂u^i matters), and if that fails too
    (conflicting secondary conditions), u^i = u^d.

    With a single secondary row, stage 1 has a closed form for the only quantity the QP needs,
    a₂ᵀu^i: a₂ᵀclip(u^d) if the box projection of u^d satisfies the row; else b₂ if the row
    can hold in the box (it is active at u^i); else max(a₂ᵀu^d, b₂) (the projection without
    the bounds). No QP is solved for it. ``exit_flags`` = ([stage 1[, stage 1 without
    bounds],] stage 2): stage-1 flags appear only when it is solved as a QP (several secondary
    rows); it is skipped when the secondary level is empty or W = 0, which leaves the
    primary-only projection.

    Args:
        u_max: Per-axis input bound [m/s²], scalar or shape (2,), > 0.
        weight: W ≥ 0, the weight of δ² [1/m²]: δ is in m²/s² and Wδ² in (m/s²)² like ‖u‖².
        k_brake: Fallback brake gain [1/s], > 0.
        tol: Tolerance on condition residuals for activity and relaxation reports [m²/s²].
    """

    name = "paper"

    def __init__(
        self, u_max: ArrayLike, weight: float, k_brake: float = 2.0, tol: float = 1e-5
    ) -> None:
        super().__init__(u_max, k_brake, tol)
        if not (math.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"weight W must be finite and >= 0, got {weight!r}")
        self.weight = float(weight)
        self._h = np.empty((2, 2))

    @classmethod
    def from_config(cls, config: FilterSettings) -> PaperFilter:
        """The filter with the configured bound, weight W and brake gain.

        Args:
            config: The planner configuration; ``accel_max`` is u_max [m/s²], ``weight`` is W
                [1/m²] and ``k_brake`` the brake gain [1/s].

        Returns:
            A new filter (the reporting tolerance at its default).
        """
        return cls(config.accel_max, config.weight, k_brake=config.k_brake)

    def levels(self, order: Sequence[int]) -> list[list[int]]:
        """The first obstacle as the primary, all the others as one secondary level."""
        order = list(order)
        return [level for level in (order[:1], order[1:]) if level]

    def _check_levels(self, levels: Sequence[Level]) -> None:
        if len(levels) > 2:
            raise ValueError(
                f"PaperFilter takes at most 2 priority levels (primary, secondary), "
                f"got {len(levels)}"
            )

    def _intermediate(self, start: int, end: int) -> tuple[float, float, list[int]]:
        """u^i of stage 1 for the secondary rows [start, end), with its DAQP exit flags."""
        ws = self._ws
        n = end - start
        ws.lower_sub[2 : 2 + n] = ws.lower2[2 + start : 2 + end]
        a2 = ws.a[start:end]
        args = (self._eye, self._f2, a2)
        u_i, _, flag, _ = daqp.solve(
            *args, ws.upper2[: 2 + n], ws.lower_sub[: 2 + n], ws.sense[: 2 + n]
        )
        flags = [int(flag)]
        if flag < 1:  # drop the box: the two leading (simple-bound) entries
            u_i, _, flag, _ = daqp.solve(
                *args, ws.upper2[2 : 2 + n], ws.lower_sub[2 : 2 + n], ws.sense[:n]
            )
            flags.append(int(flag))
            if flag < 1:
                return -float(self._f2[0]), -float(self._f2[1]), flags
        return *u_i.tolist(), flags

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        h = self._h
        h[0, 0] = h[1, 1] = 1.0
        h[0, 1] = h[1, 0] = 0.0
        flags: list[int] = []
        if len(spans) == 2 and spans[1][1] > spans[1][0] and self.weight > 0.0:
            start, end = spans[1]
            w = self.weight
            if end - start == 1:
                # One secondary row: only t = a₂ᵀu^i enters the QP, and it has a closed form.
                # If the box projection u_c of u^d satisfies the row, u^i = u_c. Otherwise, if
                # the row can hold in the box, it is active at u^i: t = b₂. If it cannot, u^i
                # is the unbounded projection of u^d onto the row: t = max(a₂ᵀu^d, b₂).
                a0, a1, b2 = self._rows[start]
                uc0 = min(max(ud0, -self._umax0), self._umax0)
                uc1 = min(max(ud1, -self._umax1), self._umax1)
                t = a0 * uc0 + a1 * uc1
                if t < b2:
                    reachable = abs(a0) * self._umax0 + abs(a1) * self._umax1 >= b2
                    t = b2 if reachable else max(a0 * ud0 + a1 * ud1, b2)
                g00, g01, g11 = a0 * a0, a0 * a1, a1 * a1
                self._f2[0] = -ud0 - w * t * a0
                self._f2[1] = -ud1 - w * t * a1
            else:
                ui0, ui1, flags = self._intermediate(start, end)
                # g·· = entries of A₂ᵀA₂; H += W A₂ᵀA₂ and f −= W A₂ᵀA₂ u^i.
                g00 = g01 = g11 = 0.0
                for a0, a1, _ in self._rows[start:end]:
                    g00 += a0 * a0
                    g01 += a0 * a1
                    g11 += a1 * a1
                self._f2[0] = -ud0 - w * (g00 * ui0 + g01 * ui1)
                self._f2[1] = -ud1 - w * (g01 * ui0 + g11 * ui1)
            h[0, 0] += w * g00
            h[1, 1] += w * g11
            h[0, 1] = h[1, 0] = w * g01
        u, flag = self._solve_rows(h, spans[0][1])
        flags.append(flag)
        if flag < 1:
            return self._fallback(vel, spans, tuple(flags), "primary infeasible with the bounds")
        u0, u1 = u.tolist()
        return self._result(u0, u1, spans, tuple(flags), None)
