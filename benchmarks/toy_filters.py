"""The paper's filter against the lexicographic one where the secondary obstacle is inactive.

Run: ``python benchmarks/toy_filters.py``. The planner moves at 1 m/s towards an active primary
disk while the secondary disk is 4 m away behind it (h₂ > 10 m², its condition slack by > 10):
a strict priority ignores the secondary; the paper's weighted form still penalises motion along
its gradient, W (a₂ᵀ(u − u^i))², and bends the input (docs/design.md §4.4).
"""

from __future__ import annotations

import numpy as np

from safewalk.safety.cbf import DiskBarrier, barrier_constraint
from safewalk.safety.filters import LexicographicFilter, PaperFilter

K1, K2, U_MAX = 3.0, 3.0, 3.0


def main() -> None:
    x = np.array([0.0, 0.0, 1.0, 0.0])  # at the origin, moving at 1 m/s along +x
    heavy = DiskBarrier((1.2, 0.3), 0.5)  # ahead: active
    light = DiskBarrier((-3.0, -3.0), 0.3)  # far behind-left: inactive
    a1, b1, h1 = barrier_constraint(x, heavy, K1, K2)
    a2, b2, h2 = barrier_constraint(x, light, K1, K2)
    u_d = np.array([2.0, 0.0])
    print(f"h1 = {h1:.3f} m², h2 = {h2:.2f} m²; secondary condition slack at u^d: "
          f"{a2 @ u_d - b2:.2f} m²/s²")
    print(f"{'filter':28s} {'u [m/s²]':>18s} {'|u - u^d|':>10s} {'a2ᵀ(u - u^d)':>13s}")
    for name, filt in (("lexicographic", LexicographicFilter(U_MAX)),
                       ("paper, W = 1", PaperFilter(U_MAX, weight=1.0)),
                       ("paper, W = 0.1", PaperFilter(U_MAX, weight=0.1))):
        res = filt(x, u_d, [[(a1, b1)], [(a2, b2)]])
        print(f"{name:28s} ({res.u[0]:+.3f}, {res.u[1]:+.3f}) {np.linalg.norm(res.u - u_d):10.3f} "
              f"{a2 @ (res.u - u_d):13.3f}")


if __name__ == "__main__":
    main()
