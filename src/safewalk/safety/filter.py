"""Safety filters: tiny QPs that minimally modify a desired planner input u^d ∈ ℝ² [m/s²].

Every filter receives the planner state x = [φ, φ̇] (m, m/s), the desired input u^d, and the
CBF conditions grouped into priority levels, highest priority first. A level is a sequence of
affine conditions aᵀu ≥ b (a in m, b in m²/s², e.g. from `barrier_constraint`). All filters
respect the box |u_j| ≤ u_max,j and return a `FilterResult`.

* `PaperFilter`: the paper's hierarchical CBF-QP exactly as printed (eqs. HCBF-QP and the
  intermediate u^i), a weighted least squares between u^d and the secondary's intermediate input.
* `LexicographicFilter`: strict priorities (Escande, Mansard & Wieber 2014) for N levels.
* `HardFilter`: every condition hard in one QP, the non-hierarchical baseline that stalls on
  an infeasible path.

Level 1 (the primary) is never relaxed. When it is infeasible together with the input bounds,
or the QP that enforces it fails (any DAQP exit flag < 1 is treated as infeasible), the filters
return the brake fallback u = clip(−k_brake φ̇, ±u_max) with status ``"fallback"`` (logged at
DEBUG level; the status is the record the planner logs); they never raise on infeasibility.
Filters keep preallocated buffers: one instance per thread.

DAQP runs with its default tolerances: a returned input may violate a condition by up to its
primal tolerance, 1e-6 m²/s² (physically nil). Tightening it to 1e-9 made DAQP declare nearly
antiparallel condition pairs (the robot between two obstacle centres, exactly the pinned case)
infeasible, falsely triggering the brake. The reporting tolerance ``tol`` defaults to 10× that.

QPs are solved by DAQP in the form min ½zᵀHz + fᵀz s.t. blower ≤ [z; Az] ≤ bupper (the leading
entries of the bounds being simple bounds on z). Its exit flags: 1 optimal, 2 soft-optimal
(only with soft constraints, unused here), −1 infeasible, −2 cycling, −3 unbounded,
−4 iteration limit, −5 non-convex, −6 overdetermined initial active set, −7 time limit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import NamedTuple

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

Constraint = tuple[NDArray[np.float64] | Sequence[float], float]
"""One affine condition (a, b) meaning aᵀu ≥ b; a has shape (2,) [m], b in m²/s²."""

Level = Sequence[Constraint]
"""The conditions of one priority level."""

Vector = NDArray[np.float64] | Sequence[float]
"""A state or input vector: a 1-D array or a sequence of floats."""

_LOG = logging.getLogger(__name__)

_INF = math.inf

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

# Initial row capacity of the preallocated QP buffers; they grow on demand.
_INITIAL_ROWS = 8


class FilterResult(NamedTuple):
    """Output of one safety-filter call.

    Immutable; a named tuple, as one is built every call and a frozen dataclass costs twice as
    much to construct.

    Attributes:
        u: The safe input [m/s²], shape (2,).
        status: ``"ok"`` (every level satisfied), ``"relaxed"`` (some lower level violated
            by more than the tolerance) or ``"fallback"`` (primary infeasible with the bounds,
            or a QP failed: u is the brake input).
        slack: Per level, the largest violation max(0, max_j (b_j − a_jᵀu)) at the returned u
            [m²/s²]; for the lexicographic filter this is the optimal slack s*_k (up to the
            solver tolerance).
        exit_flags: DAQP exit flags of the QPs solved, in the order documented by the
            filter; empty when u^d (clipped to the bounds) already satisfied every condition.
        active: Per level, whether some condition is binding or violated at u
            (a_jᵀu − b_j ≤ tol).
    """

    u: NDArray[np.float64]
    status: str
    slack: tuple[float, ...]
    exit_flags: tuple[int, ...]
    active: tuple[bool, ...]


class _Workspace:
    """Preallocated DAQP buffers for up to `rows` conditions and the box |u| ≤ u_max.

    Bound vectors are [simple bounds on the variables; bounds of the condition rows], DAQP's
    layout; their simple-bound parts are constant, the condition parts are rewritten per call.
    """

    def __init__(self, rows: int, u_max: NDArray[np.float64]) -> None:
        self.rows = rows
        self.a = np.empty((rows, 2))  # stacked condition rows a_jᵀ, level by level
        self.a_slack = np.zeros((rows, 3))  # rows [a_jᵀ, c_j] for the variables z = [u, s]
        self.lower2 = np.concatenate((-u_max, np.empty(rows)))  # variables u
        self.upper2 = np.concatenate((u_max, np.full(rows, _INF)))
        self.lower_sub = np.concatenate((-u_max, np.empty(rows)))  # u, a subset of the rows
        self.lower3 = np.concatenate((-u_max, [0.0], np.empty(rows)))  # variables [u, s ≥ 0]
        self.upper3 = np.concatenate((u_max, [_INF], np.full(rows, _INF)))
        self.sense = np.zeros(3 + rows, dtype=np.int32)  # all plain inequalities


class SafetyFilter:
    """Shared validation, condition stacking, fallback and result assembly.

    The per-call bookkeeping uses Python floats: for 2-vectors and a handful of rows this is
    several times faster than numpy calls, which would otherwise dominate DAQP's few µs.
    """

    def __init__(self, u_max: ArrayLike, k_brake: float = 2.0, tol: float = 1e-5) -> None:
        umax = np.asarray(u_max, dtype=np.float64)
        if umax.shape not in ((), (1,), (2,)):
            raise ValueError(f"u_max must be a scalar or 2 per-axis bounds, got {u_max!r}")
        umax = np.broadcast_to(umax, (2,)).copy()
        if not np.all(np.isfinite(umax)) or np.any(umax <= 0.0):
            raise ValueError(f"u_max must be finite and > 0 [m/s^2], got {u_max!r}")
        if not (math.isfinite(k_brake) and k_brake > 0.0):
            raise ValueError(f"k_brake must be finite and > 0 [1/s], got {k_brake!r}")
        if not (math.isfinite(tol) and tol > 0.0):
            raise ValueError(f"tol must be finite and > 0 [m^2/s^2], got {tol!r}")
        self.u_max = umax
        self.k_brake = float(k_brake)
        self.tol = float(tol)
        self._umax0 = float(umax[0])
        self._umax1 = float(umax[1])
        self._eye = np.eye(2)
        self._f2 = np.empty(2)
        self._ws = _Workspace(_INITIAL_ROWS, umax)
        self._rows: list[tuple[float, float, float]] = []  # (a0, a1, b) of the current call

    def __call__(self, x: Vector, u_d: Vector, levels: Sequence[Level]) -> FilterResult:
        """Filter u^d.

        Args:
            x: Planner state [φx, φy, φ̇x, φ̇y] [m, m/s], length 4; used by the fallback.
            u_d: Desired input [m/s²], length 2.
            levels: Priority levels, highest first, each a sequence of (a, b) for aᵀu ≥ b.

        Returns:
            The filtered input and diagnostics.

        Raises:
            ValueError: On malformed x, u_d or conditions, or too many levels for the filter.
        """
        # tolist() converts a whole small array at once, far cheaper than per-item float().
        x_list = x.tolist() if isinstance(x, np.ndarray) else list(x)
        ud_list = u_d.tolist() if isinstance(u_d, np.ndarray) else list(u_d)
        if len(x_list) != 4 or len(ud_list) != 2:
            raise ValueError(f"x must have 4 entries and u_d 2, got {x!r}, {u_d!r}")
        ud0 = float(ud_list[0])
        ud1 = float(ud_list[1])
        vel = (float(x_list[2]), float(x_list[3]))
        if not math.isfinite(ud0 + ud1 + vel[0] + vel[1]):
            raise ValueError("u_d and the velocity in x must be finite")
        spans = self._stack(levels)
        # Fast path, exact for every filter here: if the box projection of u^d satisfies all
        # conditions it is the minimiser of each filter's QP (the W term of the paper's filter
        # has zero gradient there).
        u0 = min(max(ud0, -self._umax0), self._umax0)
        u1 = min(max(ud1, -self._umax1), self._umax1)
        for a0, a1, b in self._rows:
            if a0 * u0 + a1 * u1 < b:
                break
        else:
            return self._result(u0, u1, spans, (), "ok")
        self._load()
        self._f2[0] = -ud0
        self._f2[1] = -ud1
        return self._solve(ud0, ud1, vel, spans)

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        """Solve the filter's QPs for u^d = (ud0, ud1); self._f2 holds −u^d."""
        raise NotImplementedError

    def _check_levels(self, levels: Sequence[Level]) -> None:
        """Reject level lists the filter cannot handle (hook for subclasses)."""

    def _stack(self, levels: Sequence[Level]) -> list[tuple[int, int]]:
        """Validate the conditions and copy them to `self._rows` as Python floats.

        Returns each level's row span [start, end). The DAQP buffers are filled only when a QP
        is needed (`_load`), which the fast path never is.
        """
        self._check_levels(levels)
        rows = self._rows
        rows.clear()
        spans: list[tuple[int, int]] = []
        total = 0.0  # any NaN/inf among the numbers makes this sum non-finite
        for level in levels:
            start = len(rows)
            for a_j, b_j in level:
                if len(a_j) != 2:
                    raise ValueError(f"condition row a must have 2 entries, got {a_j!r}")
                a0 = float(a_j[0])
                a1 = float(a_j[1])
                bj = float(b_j)
                total += a0 + a1 + bj
                rows.append((a0, a1, bj))
            spans.append((start, len(rows)))
        if not math.isfinite(total):
            raise ValueError("condition rows and bounds must be finite")
        return spans

    def _load(self) -> None:
        """Copy `self._rows` to the DAQP buffers, growing the workspace if needed.

        Fills the rows of ``ws.a`` and the condition bounds of ``ws.lower2`` (unrelaxed).
        """
        m = len(self._rows)
        if m > self._ws.rows:
            self._ws = _Workspace(max(m, 2 * self._ws.rows), self.u_max)
        a, lower2 = self._ws.a, self._ws.lower2
        for i, (a0, a1, bj) in enumerate(self._rows):
            a[i, 0] = a0
            a[i, 1] = a1
            lower2[2 + i] = bj

    def _solve_rows(self, h: NDArray[np.float64], rows: int) -> tuple[NDArray[np.float64], int]:
        """DAQP on min ½uᵀHu + fᵀu (f = self._f2) s.t. |u| ≤ u_max, a_jᵀu ≥ b_j for j < rows.

        The row bounds b_j are those currently in ``ws.lower2`` (possibly relaxed by the caller).
        """
        ws = self._ws
        n = 2 + rows
        u, _, flag, _ = daqp.solve(
            h, self._f2, ws.a[:rows], ws.upper2[:n], ws.lower2[:n], ws.sense[:n]
        )
        return u, int(flag)

    def _fallback(
        self,
        vel: tuple[float, float],
        spans: list[tuple[int, int]],
        flags: tuple[int, ...],
        reason: str,
    ) -> FilterResult:
        """Brake: u = clip(−k_brake φ̇, ±u_max), decelerating the planner towards rest."""
        _LOG.debug("safety filter fallback (brake): %s; DAQP exit flags %s", reason, flags)
        u0 = min(max(-self.k_brake * vel[0], -self._umax0), self._umax0)
        u1 = min(max(-self.k_brake * vel[1], -self._umax1), self._umax1)
        return self._result(u0, u1, spans, flags, "fallback")

    def _result(
        self,
        u0: float,
        u1: float,
        spans: list[tuple[int, int]],
        flags: tuple[int, ...],
        status: str | None,
    ) -> FilterResult:
        """Assemble the result; status None means "ok" or "relaxed" from the violations."""
        rows = self._rows
        slack = []
        active = []
        for start, end in spans:
            worst = _INF
            for j in range(start, end):
                a0, a1, b = rows[j]
                residual = a0 * u0 + a1 * u1 - b
                if residual < worst:
                    worst = residual
            slack.append(0.0 if worst >= 0.0 else -worst)
            active.append(worst <= self.tol)
        if status is None:
            status = "relaxed" if max(slack, default=0.0) > self.tol else "ok"
        return FilterResult(np.array((u0, u1)), status, tuple(slack), flags, tuple(active))


class HardFilter(SafetyFilter):
    """All conditions hard: u* = argmin ‖u − u^d‖² s.t. aᵀu ≥ b for every level, |u| ≤ u_max.

    One DAQP solve (``exit_flags == (flag,)``); if it is infeasible, the brake fallback.

    Args:
        u_max: Per-axis input bound [m/s²], scalar or shape (2,), > 0.
        k_brake: Fallback brake gain [1/s], > 0.
        tol: Tolerance on condition residuals for activity and relaxation reports [m²/s²].
    """

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        u, flag = self._solve_rows(self._eye, len(self._rows))
        if flag < 1:
            return self._fallback(vel, spans, (flag,), "conditions infeasible with the bounds")
        return self._result(*u.tolist(), spans, (flag,), None)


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

    This is a weighted least squares, not a strict priority (DESIGN.md 3, item 4): the secondary
    may be violated when it need not be, motion along ∇h₂ is penalised even when h₂ is far and
    inactive, and since a₂ = 2(φ − B₂) the effective weight W‖a₂‖² grows with distance².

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

    def __init__(
        self, u_max: ArrayLike, weight: float, k_brake: float = 2.0, tol: float = 1e-5
    ) -> None:
        super().__init__(u_max, k_brake, tol)
        if not (math.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"weight W must be finite and >= 0, got {weight!r}")
        self.weight = float(weight)
        self._h = np.empty((2, 2))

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
        return self._result(*u.tolist(), spans, tuple(flags), None)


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

    Note: the goal (u^d) ranks below every level. At a deadlock in front of two obstacles,
    where braking satisfies both, nothing conflicts, nothing is relaxed, and the filter stalls
    like `HardFilter`. To let progress outrank an obstacle, pass a tracking level (rows
    ±e_iᵀu ≥ ±u^d_i) above it.

    Args:
        u_max: Per-axis input bound [m/s²], scalar or shape (2,), > 0.
        k_brake: Fallback brake gain [1/s], > 0.
        tol: Tolerance on condition residuals for activity and relaxation reports [m²/s²].
    """

    def __init__(self, u_max: ArrayLike, k_brake: float = 2.0, tol: float = 1e-5) -> None:
        super().__init__(u_max, k_brake, tol)
        self._h3 = np.diag([_SLACK_REGULARISATION, _SLACK_REGULARISATION, 1.0])
        self._f3 = np.zeros(3)
        u0, u1 = self._umax0, self._umax1
        self._box: list[tuple[float, float]] = [(-u0, -u1), (u0, -u1), (u0, u1), (-u0, u1)]

    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        rows = self._rows
        m = len(rows)
        u, flag = self._solve_rows(self._eye, m)
        flags = [flag]
        if flag >= 1:
            return self._result(*u.tolist(), spans, tuple(flags), None)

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
    best = (_INF, x0, x1)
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
