"""Shared timing helper for the benchmark scripts (run them as ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def time_calls(fn: Callable[[], object], calls: int) -> tuple[float, float]:
    """Median and 99th percentile of one call's duration [µs], after a warm-up."""
    for _ in range(min(calls, 500)):  # warm caches and allocator
        fn()
    samples = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        t0 = clock()
        fn()
        samples[i] = clock() - t0
    return float(np.median(samples)) / 1e3, float(np.percentile(samples, 99)) / 1e3
