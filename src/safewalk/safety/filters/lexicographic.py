"""`LexicographicFilter`: strict priorities for N levels (Escande, Mansard & Wieber 2014).

The stages after the first QP are exact geometry on the convex polygon of inputs the higher
levels allow (`_clip`, `_clip_level`, `_project`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import daqp
import numpy as np
from numpy.typing import ArrayLike

from safewalk.safety.filters.base import FilterResult, Level, SafetyFilter, Vector

# Weight ε of the ½ε‖u − u^d‖² regulariser in the lexicographic slack stages, relative to the
# slack term ½s². It makes the stage Hessian positive definite (DAQP needs it) and picks, among
# inputs of equal least violation, the one closest to u^d. Where the least violation is a kink
# (the usual case) it changes nothing as long as s*·‖a‖ > ε‖u − u^d‖; otherwise it biases s*
# upwards by at most about ε‖u − u^d‖/‖a‖ ≲ 1e-5 m²/s² for planner-sized numbers (the lower level
# is relaxed slightly more than necessary, never the primary). 1e-8 was tried and is too
# ill-conditioned: DAQP then called feasible stages infeasible.
_SLACK_REGULARISATION = 1e-6

# Extra relaxation of lower levels beyond their found slack in the later lexicographic stages
# [m²/s²]. Relaxing by exactly s* can leave a feasible set only round-off wide (e.g. a single
# vertex), which DAQP may call infeasible; this is far below the reporting tolerance `tol`.
_SLACK_CUSHION = 1e-9

# Tolerance of the polygon stages of the lexicographic filter [m²/s²]: a vertex within it of a
# half-plane counts as inside. Far below DAQP's primal tolerance (1e-6) and the reporting
# tolerance `tol`; it only keeps round-off from emptying a polygon that is a point or a segment.
_CLIP_TOL = 1e-9

# DAQP's default primal feasibility tolerance [m²/s²]: a slack it returns may undershoot the
# exact least violation by up to this much.
_DAQP_PRIMAL_TOL = 1e-6


class LexicographicFilter(SafetyFilter):
    """Strict-priority filter for N levels (Escande, Mansard & Wieber 2014).

    Level 1 is hard. For k = 2..N, a slack stage finds the least violation of level k that the
    higher levels allow (one slack per level, so s_k is the worst violation in the level):

        s*_k = min s   s.t.  A_j u ≥ b_j − s*_j (j < k, s*_1 = 0),  A_k u + s ≥ b_k,  s ≥ 0,
                             |u| ≤ u_max.

    The final stage returns the input closest to u^d:

        u* = argmin ½‖u − u^d‖²   s.t.  A_k u ≥ b_k − s*_k (all k), |u| ≤ u_max.

    Shortcut (exact): a first DAQP QP with every level hard; if it is feasible, all s*_k = 0
    and it is already the final stage (the usual case when approaching obstacles).

    Otherwise the levels conflict, and in two dimensions the stages are exact geometry on the
    convex polygon P_k = {|u| ≤ u_max, A_j u ≥ b_j − s*_j for j ≤ k}, kept as its vertex list
    and clipped by one half-plane per row (Sutherland–Hodgman). A single-row level (one
    obstacle) is a linear program over P_{k−1}, solved at the vertices:
    s*_k = max(0, b_k − max_{v ∈ P_{k−1}} a_kᵀv). A level of several rows (e.g. the planner's
    tracking level) is solved by DAQP in z = [u, s] as min ½s² + ½ε‖u − u^d‖²: on s ≥ 0 the
    minimisers of ½s² and s coincide, and ε = 1e-6 (`_SLACK_REGULARISATION`) only makes the
    Hessian positive definite, shifting s*_k up by at most ~1e-5 m²/s². The final stage is the
    Euclidean projection of u^d onto P_N: u^d itself if inside, else the nearest point on its
    boundary edges. This replaces two of the three QPs of a conflict by a few dozen flops.

    A multi-row level that the polygon shows satisfiable as it is needs no slack stage (this
    also keeps the ε bias off levels that do not conflict).

    ``exit_flags`` = (all hard[, DAQP slack stage of each conflicting multi-row lower level, in
    order]). If the
    primary is infeasible with the bounds (P_1 empty), the brake fallback. Conflicting levels
    are relaxed by s*_k + `_SLACK_CUSHION` (1e-9 m²/s²) so that P_k keeps a non-empty
    interior against round-off; a DAQP slack, which may undershoot by up to DAQP's primal
    tolerance, is first raised by that tolerance (1e-6). Should a DAQP slack stage fail, s*_k
    is taken at the best vertex of P_{k−1} instead (an upper bound of the exact value, never
    a violation of a higher level).

    Note: the goal (u^d) ranks below every level it is handed. At a deadlock in front of two
    obstacles, where braking satisfies both, nothing conflicts, nothing is relaxed, and the
    filter stalls like `HardFilter`. To let progress outrank an obstacle, a tracking level
    (rows ±e_iᵀu ≥ ±u^d_i) must rank above it: `with_progress` puts one below the primary.

    Args:
        u_max: Per-axis input bound [m/s²], scalar or shape (2,), > 0.
        k_brake: Fallback brake gain [1/s], > 0.
        tol: Tolerance on condition residuals for activity and relaxation reports [m²/s²].
    """

    name = "lexicographic"

    def __init__(self, u_max: ArrayLike, k_brake: float = 2.0, tol: float = 1e-5) -> None:
        super().__init__(u_max, k_brake, tol)
        self._h3 = np.diag([_SLACK_REGULARISATION, _SLACK_REGULARISATION, 1.0])
        self._f3 = np.zeros(3)
        u0, u1 = self._umax0, self._umax1
        self._box: list[tuple[float, float]] = [(-u0, -u1), (u0, -u1), (u0, u1), (-u0, u1)]

    def levels(self, order: Sequence[int]) -> list[list[int]]:
        """One level per obstacle, in the order given."""
        return [[i] for i in order]

    def with_progress(self, levels: list[Level], u_des: Vector) -> list[Level]:
        """Insert the tracking level u = u^d (rows ±e_iᵀu ≥ ±u^d_i) right below the primary.

        Progress then ranks between the primary and the lower obstacles (the paper's
        hierarchy: avoid the heavy box, reach the goal, then avoid the light one); without it,
        braking would satisfy every obstacle level and the filter would stall (see the class
        note). With one level there is no lower obstacle for progress to outrank.

        Args:
            levels: The obstacles' condition levels, highest first.
            u_des: The desired input u^d [m/s²], length 2.

        Returns:
            ``levels`` with the tracking level second, or ``levels`` itself for one level or
            none.
        """
        if len(levels) < 2:
            return levels
        u0, u1 = float(u_des[0]), float(u_des[1])
        tracking = [((1.0, 0.0), u0), ((-1.0, 0.0), -u0), ((0.0, 1.0), u1), ((0.0, -1.0), -u1)]
        return [levels[0], tracking, *levels[1:]]

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        rows = self._rows
        m = len(rows)
        u, flag = self._solve_rows(self._eye, m)
        flags = [flag]
        if flag >= 1:
            u0, u1 = u.tolist()
            return self._result(u0, u1, spans, tuple(flags), None)

        polygon = self._box
        for a0, a1, b in rows[spans[0][0] : spans[0][1]]:
            polygon = _clip(polygon, a0, a1, b)
        if not polygon:
            return self._fallback(vel, spans, tuple(flags), "primary infeasible with the bounds")

        bounds = [b for _, _, b in rows]  # b_j − s*_k, relaxed level by level
        ws = self._ws
        a_slack, lower3 = ws.a_slack, ws.lower3
        previous = None
        for k in range(1, len(spans)):
            start, end = spans[k]
            if end == start:
                continue
            level = rows[start:end]
            if end - start == 1:
                a0, a1, b = level[0]
                relax = max(0.0, b - max(a0 * v0 + a1 * v1 for v0, v1 in polygon))
                clipped = _clip_level(polygon, level, relax + _SLACK_CUSHION)
            else:
                # Satisfiable as it is (exactly decided on the polygon): no slack stage.
                clipped = _clip_level(polygon, level, _SLACK_CUSHION)
                relax = 0.0
                if not clipped:
                    lower3[3 : 3 + end] = bounds[:end]
                    if previous is None:  # first DAQP slack stage: load its other buffers
                        self._f3[0] = -_SLACK_REGULARISATION * ud0
                        self._f3[1] = -_SLACK_REGULARISATION * ud1
                        a_slack[:m, :2] = ws.a[:m]
                        a_slack[:m, 2] = 0.0
                    else:  # the slack column belongs to level k only
                        a_slack[previous[0] : previous[1], 2] = 0.0
                    a_slack[start:end, 2] = 1.0
                    previous = (start, end)
                    z, _, flag, _ = daqp.solve(
                        self._h3, self._f3, a_slack[:end], ws.upper3[: 3 + end],
                        lower3[: 3 + end], ws.sense[: 3 + end],
                    )
                    flags.append(int(flag))
                    if flag >= 1:
                        # DAQP's s may undershoot by up to its primal tolerance.
                        relax = max(float(z[2]), 0.0) + _DAQP_PRIMAL_TOL
                        clipped = _clip_level(polygon, level, relax + _SLACK_CUSHION)
            if not clipped:
                # The DAQP stage failed: relax to the best vertex's violation.
                relax = min(
                    max(b - a0 * v0 - a1 * v1 for a0, a1, b in level) for v0, v1 in polygon
                )
                relax = max(relax, 0.0)
                clipped = _clip_level(polygon, level, relax + _SLACK_CUSHION)
            polygon = clipped
            relax += _SLACK_CUSHION
            for j in range(start, end):
                bounds[j] -= relax
        u0, u1 = _project(polygon, rows, bounds, ud0, ud1, self._umax0, self._umax1)
        return self._result(u0, u1, spans, tuple(flags), None)


def _clip(
    polygon: list[tuple[float, float]], a0: float, a1: float, b: float
) -> list[tuple[float, float]]:
    """Clip a convex polygon (vertices in order) to the half-plane a0·u0 + a1·u1 ≥ b.

    Sutherland–Hodgman for one edge: keep the vertices inside (up to `_CLIP_TOL`), insert the
    crossing point of every edge that enters or leaves. Returns the (possibly empty or
    degenerate: a segment or a point) clipped polygon, vertices in the same order.
    """
    out: list[tuple[float, float]] = []
    if not polygon:
        return out
    p0, p1 = polygon[-1]
    dp = a0 * p0 + a1 * p1 - b
    for q0, q1 in polygon:
        dq = a0 * q0 + a1 * q1 - b
        q_inside = dq >= -_CLIP_TOL
        if q_inside != (dp >= -_CLIP_TOL):  # the edge crosses the line: dp ≠ dq
            t = dp / (dp - dq)
            out.append((p0 + t * (q0 - p0), p1 + t * (q1 - p1)))
        if q_inside:
            out.append((q0, q1))
        p0, p1, dp = q0, q1, dq
    return out


def _clip_level(
    polygon: list[tuple[float, float]], level: Sequence[tuple[float, float, float]], relax: float
) -> list[tuple[float, float]]:
    """Clip a polygon by every row of a level, each relaxed to a_jᵀu ≥ b_j − relax."""
    for a0, a1, b in level:
        polygon = _clip(polygon, a0, a1, b - relax)
    return polygon


def _project(
    polygon: list[tuple[float, float]],
    rows: Sequence[tuple[float, float, float]],
    bounds: Sequence[float],
    x0: float,
    x1: float,
    umax0: float,
    umax1: float,
) -> tuple[float, float]:
    """Euclidean projection of (x0, x1) onto a non-empty convex polygon.

    The polygon is the box |u| ≤ u_max cut by the rows a_jᵀu ≥ bounds_j; a point that
    satisfies them all (up to `_CLIP_TOL`) is its own projection. Otherwise the nearest point
    lies on the boundary: the nearest over the edges, each a segment p + t(q − p), t ∈ [0, 1].
    """
    if abs(x0) <= umax0 and abs(x1) <= umax1:
        for (a0, a1, _), bj in zip(rows, bounds, strict=True):
            if a0 * x0 + a1 * x1 < bj - _CLIP_TOL:
                break
        else:
            return x0, x1
    best = (math.inf, x0, x1)
    p0, p1 = polygon[-1]
    for q0, q1 in polygon:
        e0, e1 = q0 - p0, q1 - p1
        length2 = e0 * e0 + e1 * e1
        t = ((x0 - p0) * e0 + (x1 - p1) * e1) / length2 if length2 > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        c0, c1 = p0 + t * e0, p1 + t * e1
        d2 = (c0 - x0) ** 2 + (c1 - x1) ** 2
        if d2 < best[0]:
            best = (d2, c0, c1)
        p0, p1 = q0, q1
    return best[1], best[2]
