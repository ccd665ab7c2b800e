"""Per-call latency of the numba WBC kernels against the numpy reference, and their JIT cost.

Run: ``python benchmarks/bench_kernels.py [--calls N]``. Inputs are dense random matrices of the
controller's sizes (nv = 32, 10 motors): single support IK J_h 19×32, task 11×32, feed-forward
J_h 20×32 (the IK rows plus one roll row); double support IK J_h 24×32, task 6×32, feed-forward
J_h 20×32. Dense inputs are the worst case for the kernels (they skip zero entries of the
left factor; real Jacobians are sparse). Prints the median and 99th percentile per call in µs
after a warm-up, then the first-call time of every kernel in a fresh process with an empty
on-disk cache (compile and write) and again with that cache filled (load).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
from collections.abc import Callable

import numpy as np
from timing import time_calls

from safewalk.wbc import kernels as nb
from safewalk.wbc import linalg as la

# The numpy reference is a test oracle: it lives with the tests, outside the package.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import wbc_reference as ref

NV = 32
MOTOR_DOFS = np.array([6, 7, 8, 9, 12, 19, 20, 21, 22, 25], dtype=np.int64)
IK_RCOND = 1e-4
FF_RCOND = 1e-6

# Run in a subprocess: import and first-call each kernel, print one "name seconds" line each.
_FIRST_CALL_SCRIPT = """
import time
t0 = time.perf_counter()
import numpy as np
from safewalk.wbc import kernels as nb
from safewalk.wbc import linalg as la
print("import", time.perf_counter() - t0)
rng = np.random.default_rng(0)
jh, extra, task = rng.normal(size=(19, 32)), rng.normal(size=(1, 32)), rng.normal(size=(11, 32))
jh[:4] = np.eye(4, 32, 8)  # locked springs
e, v, c = rng.normal(size=11), rng.normal(size=11), rng.normal(size=32)
dofs, mask = np.arange(10, dtype=np.int64), np.zeros(10, dtype=np.bool_)
calls = [
    ("nullspace_basis_nb", lambda: la.nullspace_basis_nb(jh)),
    ("nullspace_reduce_nb", lambda: la.nullspace_reduce_nb(la.nullspace_basis_nb(jh), extra)),
    ("projected_ik_nb", lambda: nb.projected_ik_nb(task, la.nullspace_basis_nb(jh), e, v, 1e-4)),
    ("gravity_feedforward_nb",
     lambda: nb.gravity_feedforward_nb(la.nullspace_basis_nb(jh), dofs, c, mask, 1e-6)),
    ("wbc_solve_nb",
     lambda: nb.wbc_solve_nb(jh, 14, task, e, v, 1e-4, extra, True, dofs, c, mask, 1e-6, 32)),
]
for name, fn in calls:
    t0 = time.perf_counter()
    fn()
    print(name, time.perf_counter() - t0)
"""


def _first_calls(cache_dir: str) -> list[tuple[str, float]]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL_SCRIPT], env=env, check=True,
                         capture_output=True, text=True).stdout
    return [(name, float(sec)) for name, sec in (line.split() for line in out.splitlines())]


def _cases(rng: np.random.Generator) -> list[tuple[str, Callable[[], object],
                                                   Callable[[], object]]]:
    """(label, numpy reference call, numba call) for each kernel at the controller's sizes."""
    cases = []
    bias = rng.normal(size=NV)
    none_passive = np.zeros(MOTOR_DOFS.size, dtype=np.bool_)
    toe_passive = none_passive.copy()
    toe_passive[4] = True
    for phase, m_ik, k, m_ff in (("SS", 19, 11, 20), ("DS", 24, 6, 20)):
        jh = rng.normal(size=(m_ik, NV))
        # The closure (14 rows) comes first; its first 4 rows lock 4 spring dofs.
        jh[:4] = 0.0
        jh[np.arange(4), np.array([10, 11, 23, 24])] = 1.0
        task = rng.normal(size=(k, NV))
        err, vel = rng.normal(size=k), rng.normal(size=k)
        z = la.nullspace_basis_nb(jh)
        ff_jh = np.vstack((jh, rng.normal(size=(1, NV)))) if phase == "SS" else (
            rng.normal(size=(m_ff, NV)))
        z_ff = la.nullspace_basis_nb(ff_jh)
        passive = toe_passive if phase == "SS" else none_passive
        cases += [
            (f"{phase} nullspace_basis {m_ik}x{NV}",
             lambda jh=jh: ref.nullspace_basis(jh), lambda jh=jh: la.nullspace_basis_nb(jh)),
            (f"{phase} projected_ik {k}x{NV}",
             lambda t=task, z=z, e=err, v=vel: ref.projected_ik(t, z, e, v, IK_RCOND),
             lambda t=task, z=z, e=err, v=vel: nb.projected_ik_nb(t, z, e, v, IK_RCOND)),
            (f"{phase} nullspace_basis {m_ff}x{NV} (FF)",
             lambda a=ff_jh: ref.nullspace_basis(a), lambda a=ff_jh: la.nullspace_basis_nb(a)),
            (f"{phase} gravity_feedforward",
             lambda z=z_ff, p=passive: ref.gravity_feedforward(z, MOTOR_DOFS, bias, p, FF_RCOND),
             lambda z=z_ff, p=passive: nb.gravity_feedforward_nb(z, MOTOR_DOFS, bias, p,
                                                                 FF_RCOND)),
        ]
        if phase == "SS":
            extra = np.ascontiguousarray(ff_jh[-1:])
            cases.append(("SS nullspace_reduce +1 row (vs FF QR)",
                          lambda a=ff_jh: ref.nullspace_basis(a),
                          lambda z=z, x=extra: la.nullspace_reduce_nb(z, x)))
            ff_arg, extends = extra, True
        else:
            # The closure plus the feet's 6 force rows.
            ff_arg, extends = np.ascontiguousarray(ff_jh[14:]), False
            ff_jh = np.vstack((jh[:14], ff_arg))

        def reference(jh=jh, t=task, e=err, v=vel, a=ff_jh, p=passive) -> object:
            ref.projected_ik(t, ref.nullspace_basis(jh), e, v, IK_RCOND)
            return ref.gravity_feedforward(ref.nullspace_basis(a), MOTOR_DOFS, bias, p, FF_RCOND)

        cases.append((f"{phase} whole tick (wbc_solve_nb)", reference,
                      lambda jh=jh, t=task, e=err, v=vel, f=ff_arg, x=extends, p=passive:
                      nb.wbc_solve_nb(jh, 14, t, e, v, IK_RCOND, f, x, MOTOR_DOFS, bias, p,
                                      FF_RCOND, NV)))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    calls = parser.parse_args().calls

    print(f"{'call':40s} {'numpy med':>10s} {'p99':>8s} {'numba med':>10s} {'p99':>8s} "
          f"{'speed-up':>8s}   [µs, {calls} calls]")
    for label, reference, kernel in _cases(np.random.default_rng(0)):
        ref_med, ref_p99 = time_calls(reference, calls)
        nb_med, nb_p99 = time_calls(kernel, calls)
        print(f"{label:40s} {ref_med:10.1f} {ref_p99:8.1f} {nb_med:10.1f} {nb_p99:8.1f} "
              f"{ref_med / nb_med:7.1f}x")

    with tempfile.TemporaryDirectory() as cache_dir:
        cold = _first_calls(cache_dir)
        warm = _first_calls(cache_dir)
    print(f"\n{'first call in a new process':40s} {'cold cache':>10s} {'warm cache':>10s}   [s]")
    for (name, cold_s), (_, warm_s) in zip(cold, warm, strict=True):
        print(f"{name:40s} {cold_s:10.3f} {warm_s:10.3f}")
    print(f"{'total (import + all first calls)':40s} {sum(s for _, s in cold):10.3f} "
          f"{sum(s for _, s in warm):10.3f}")


if __name__ == "__main__":
    main()
