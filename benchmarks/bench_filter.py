"""Per-call latency of the safety filters with two obstacles.

Run: ``python benchmarks/bench_filter.py [--calls N]``. Prints median and 99th percentile in µs
of: the CBF rows (two `barrier_constraint` calls); each filter's ``__call__`` on three states: clear
of the obstacles (u^d passes, no QP), approaching them (QPs, no conflict) and pinned between
them (primary and secondary conflict); and one raw ``daqp.solve`` of the same 2-variable,
2-condition size, the floor any DAQP-based filter pays per QP.
"""

from __future__ import annotations

import argparse

import daqp
import numpy as np
from timing import time_calls

from safewalk.safety.cbf import DiskBarrier, barrier_constraint
from safewalk.safety.filters import HardFilter, LexicographicFilter, PaperFilter

K1 = K2 = 3.0
U_MAX = 3.0
HEAVY = DiskBarrier((2.0, 0.35), 0.5)
LIGHT = DiskBarrier((2.0, -0.35), 0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000)
    calls = parser.parse_args().calls

    # Far from the pair: u_d already satisfies both conditions (fast path, no QP).
    x_clear = np.array([-2.0, 0.0, 0.5, 0.0])
    # Approaching the overlapping pair, both conditions violated by u_d: every filter solves.
    x_approach = np.array([1.2, 0.05, 0.8, 0.0])
    # Inside the light disk next to the heavy one: primary and secondary conflict, so the
    # lexicographic filter's all-hard QP fails and its polygon stages decide.
    x_conflict = np.array([2.0, -0.2, 0.0, 0.0])
    u_d = np.array([3.0, 0.0])

    def rows(x: np.ndarray) -> list[list[tuple[np.ndarray, float]]]:
        a1, b1, _ = barrier_constraint(x, HEAVY, K1, K2)
        a2, b2, _ = barrier_constraint(x, LIGHT, K1, K2)
        return [[(a1, b1)], [(a2, b2)]]

    results: list[tuple[str, float, float, str]] = []
    results.append(("barrier_constraint x2", *time_calls(lambda: rows(x_approach), calls), ""))
    filters = {
        "PaperFilter (W=1)": PaperFilter(U_MAX, weight=1.0),
        "LexicographicFilter": LexicographicFilter(U_MAX),
        "HardFilter": HardFilter(U_MAX),
    }
    for case, x in (("clear", x_clear), ("approach", x_approach), ("conflict", x_conflict)):
        levels = rows(x)
        for name, filt in filters.items():
            res = filt(x, u_d, levels)
            note = f"{res.status}, {len(res.exit_flags)} QP"
            call = lambda f=filt, lv=levels, xx=x: f(xx, u_d, lv)  # noqa: E731
            results.append((f"{name} [{case}]", *time_calls(call, calls), note))

    levels = rows(x_approach)
    h = np.eye(2)
    f = -u_d
    a = np.array([levels[0][0][0], levels[1][0][0]])
    upper = np.array([U_MAX, U_MAX, np.inf, np.inf])
    lower = np.array([-U_MAX, -U_MAX, levels[0][0][1], levels[1][0][1]])
    sense = np.zeros(4, dtype=np.int32)
    raw = time_calls(lambda: daqp.solve(h, f, a, upper, lower, sense), calls)
    results.append(("raw daqp.solve (2 var, 2 rows + box)", *raw, ""))

    print(f"{'call':44s} {'median µs':>10s} {'p99 µs':>10s}  notes   ({calls} calls)")
    for name, med, p99, note in results:
        print(f"{name:44s} {med:10.2f} {p99:10.2f}  {note}")


if __name__ == "__main__":
    main()
