"""Named faults of the control stack: a layer produced, or was handed, a non-finite value.

Every stage boundary of a control tick is checked (``require_finite``), so a NaN is named where
it first appears instead of surfacing as a NaN torque, a solver error or a silently reset
simulation further down. The check of an array is compiled (numba): a numpy ``isfinite().all()``
costs several µs of call overhead on a 10-vector, the compiled loop well under one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from numba import types as nt

from safewalk.kernel_types import F1, F8

# The arrays the control tick checks: 1-D and 2-D, writable or read-only (perception's),
# compiled eagerly at import (cached), so that no episode pays for compilation.
_CHECKED = tuple(nt.Array(F8, ndim, "C", readonly=readonly)
                 for ndim in (1, 2) for readonly in (False, True))

FAULT_LAYERS = ("physics", "perception", "navigation", "safety", "gait", "wbc")
"""Where a `ControlFault` can be detected, in the order data flows through a control tick."""


class ControlFault(RuntimeError):
    """A layer produced, or was handed, a non-finite value: the episode cannot go on.

    Attributes:
        layer: One of `FAULT_LAYERS`: ``physics`` (the simulated robot state), ``perception``
            (the perceived boxes), ``navigation`` (the desired velocity), ``safety`` (the CBF
            planner's command), ``gait`` (the H-LIP step, DOB correction included), ``wbc``
            (the IK targets and the feed-forward torque).
        message: What was non-finite.
    """

    def __init__(self, layer: str, message: str) -> None:
        super().__init__(f"{layer}: {message}")
        self.layer = layer
        self.message = message


def require_finite(layer: str, what: str, value: np.ndarray | Sequence[float]) -> None:
    """Raise `ControlFault` for ``layer`` unless every entry of ``value`` is finite.

    Args:
        layer: One of `FAULT_LAYERS`.
        what: The quantity, with its unit, for the message.
        value: The values to check.

    Raises:
        ControlFault: Some entry is NaN or infinite.
    """
    if isinstance(value, np.ndarray):
        finite = all_finite(value)
    else:
        # A loop, not all() over a generator: this runs on 2-tuples every tick.
        finite = True
        for v in value:
            if not math.isfinite(v):
                finite = False
                break
    if not finite:
        raise ControlFault(layer, f"non-finite {what}: {np.asarray(value).tolist()}")


@numba.njit([(array,) for array in _CHECKED], cache=True)
def all_finite(values: np.ndarray) -> bool:
    """Whether every entry of ``values`` (any shape and layout) is finite."""
    for v in values.flat:
        if not math.isfinite(v):
            return False
    return True


@numba.njit((F1,), cache=True)
def max_abs(values: np.ndarray) -> float:
    """The largest |v| over the entries of ``values`` (0 for none; a NaN entry gives NaN)."""
    out = 0.0
    for v in values.flat:
        a = abs(v)
        if a > out or a != a:
            out = a
    return out
