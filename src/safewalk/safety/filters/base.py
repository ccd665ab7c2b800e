"""The safety-filter contract: the base class every filter of `safewalk.safety.filters` extends.

A filter minimally modifies a desired planner input u^d ∈ ℝ² [m/s²]. It receives the planner
state x = [φ, φ̇] (m, m/s), u^d, and the CBF conditions grouped into priority levels, highest
priority first. A level is a sequence of affine conditions aᵀu ≥ b (a in m, b in m²/s², e.g.
from `barrier_constraint`). Every filter respects the box |u_j| ≤ u_max,j and returns a
`FilterResult`.

Level 1 (the primary) is never relaxed. When it is infeasible together with the input bounds,
or the QP that enforces it fails (any DAQP exit flag < 1 is treated as infeasible), the filters
return the brake fallback u = clip(−k_brake φ̇, ±u_max) with status ``"fallback"`` (logged at
DEBUG level; the status is the record the planner logs); they never raise on infeasibility.
Filters keep preallocated buffers: one instance per thread.

A filter also owns how the planner feeds it: which obstacles share a priority level
(`SafetyFilter.levels`) and any level it needs beyond the obstacles' (`SafetyFilter.with_progress`).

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

import abc
import logging
import math
from collections.abc import Sequence
from typing import ClassVar, NamedTuple, Protocol

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

Constraint = tuple[NDArray[np.float64] | Sequence[float], float]
"""One affine condition (a, b) meaning aᵀu ≥ b; a has shape (2,) [m], b in m²/s²."""

Level = Sequence[Constraint]
"""The conditions of one priority level."""

class FilterSettings(Protocol):
    """What a filter reads of the safety configuration (``safewalk.config.SafetyConfig``).

    A protocol rather than the config class, so that the configuration can validate filter
    names against `FILTERS` without the filters depending on it.
    """

    @property
    def accel_max(self) -> float:
        """Bound |u_j| on the planner's acceleration per axis [m/s²]."""

    @property
    def weight(self) -> float:
        """Weight of the paper's secondary relaxation δ² [1/m²]."""

    @property
    def k_brake(self) -> float:
        """Gain of the brake fallback u = −k_brake φ̇ [1/s]."""


Vector = NDArray[np.float64] | Sequence[float]
"""A state or input vector: a 1-D array or a sequence of floats."""

_LOG = logging.getLogger(__name__)

_INF = math.inf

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



class SafetyFilter(abc.ABC):
    """Shared validation, condition stacking, fallback and result assembly.

    A subclass sets `name` (its key in `safewalk.safety.filters.FILTERS` and the value of
    ``controller.safety.filter``), implements `levels` and `_solve`, and overrides `from_config`
    when it takes parameters beyond the bounds and the brake gain, `with_progress` when it needs
    a level of its own, and `_check_levels` when it accepts only some level lists.

    The per-call bookkeeping uses Python floats: for 2-vectors and a handful of rows this is
    several times faster than numpy calls, which would otherwise dominate DAQP's few µs.

    Attributes:
        name: The filter's name in the configuration.
    """

    name: ClassVar[str]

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

    @classmethod
    def from_config(cls, config: FilterSettings) -> SafetyFilter:
        """The filter with the configured input bound and brake gain.

        Args:
            config: The planner configuration; ``accel_max`` is u_max [m/s²] and ``k_brake``
                the brake gain [1/s].

        Returns:
            A new filter (the reporting tolerance at its default).
        """
        return cls(config.accel_max, k_brake=config.k_brake)

    @abc.abstractmethod
    def levels(self, order: Sequence[int]) -> list[list[int]]:
        """Group obstacle indices into this filter's priority levels.

        Args:
            order: Obstacle indices, highest priority first, each once.

        Returns:
            The levels, highest first, each a non-empty list of obstacle indices; read in turn
            they are ``order`` itself (no levels for no obstacles).
        """

    def with_progress(self, levels: list[Level], u_des: Vector) -> list[Level]:
        """The condition levels to filter with, from the obstacles' levels and u^d.

        The hook through which a filter ranks progress towards the goal among the obstacles;
        the obstacles' levels keep their order and the primary stays first. This default adds
        nothing.

        Args:
            levels: The obstacles' condition levels, highest first, as grouped by `levels`.
            u_des: The desired input u^d [m/s²], length 2.

        Returns:
            ``levels`` itself.
        """
        return levels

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

    @abc.abstractmethod
    def _solve(
        self, ud0: float, ud1: float, vel: tuple[float, float], spans: list[tuple[int, int]]
    ) -> FilterResult:
        """Solve the filter's QPs for u^d = (ud0, ud1); self._f2 holds −u^d."""

    def _check_levels(self, levels: Sequence[Level]) -> None:
        """Reject level lists the filter cannot handle (hook for subclasses; any by default)."""
        return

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
        """Assemble the result; status None means "ok" or "relaxed" from the violations.

        The input is clamped to the box |u_j| ≤ u_max,j first: the box is a hard bound, and
        the solvers and polygon stages may land outside it by their tolerances (measured: 4e-9
        m/s² past it from the lexicographic polygon stages).
        """
        u0 = min(max(u0, -self._umax0), self._umax0)
        u1 = min(max(u1, -self._umax1), self._umax1)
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

