"""Mass-estimation sweep: random box masses, sides and frictions on the paper's layout.

Each run probes both boxes (``controller.probe.enabled``) and stops when the probing is over;
it reports whether the priority order is right, each estimator's relative error per box, and
whether the robot fell while probing::

    python benchmarks/estimation_sweep.py [--runs 20] [--workers 2] [--seed 0]

Draws: masses uniform in [2, 30] kg with heavier / lighter >= 1.5, the heavy box on a random
side, each box's box–floor μ uniform in [0.3, 0.6].
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from safewalk.estimation.mass import ESTIMATORS


def _draw(rng: np.random.Generator) -> dict:
    while True:
        m = rng.uniform(2.0, 30.0, size=2)
        if m.max() / m.min() >= 1.5:
            break
    heavy_left = bool(rng.integers(2))
    return {"heavy_kg": float(m.max()), "light_kg": float(m.min()), "heavy_left": heavy_left,
            "mu_heavy": float(rng.uniform(0.3, 0.6)), "mu_light": float(rng.uniform(0.3, 0.6))}


def _run(job: tuple[int, dict]) -> dict:
    index, draw = job
    from safewalk.runner import Episode
    from safewalk.scenario import load_scenario

    y_heavy = 0.4 if draw["heavy_left"] else -0.4
    overrides = [
        "controller.probe.enabled=true", "duration_s=24",
        f"obstacles.heavy.mass_kg={draw['heavy_kg']}",
        f"obstacles.light.mass_kg={draw['light_kg']}",
        f"obstacles.heavy.friction={draw['mu_heavy']}",
        f"obstacles.light.friction={draw['mu_light']}",
        f"obstacles.heavy.position=[1.0,{y_heavy}]", f"obstacles.light.position=[1.0,{-y_heavy}]",
    ]
    s = Episode(load_scenario("paper", overrides), seed=index).run()
    probe_done = s["probe_done_time_s"]
    out = {"run": index, **draw, "status": s["status"], "priority": s["priority"],
           "order_right": s["priority"] == ["heavy", "light"],
           "fell_while_probing": s["fell"] and (probe_done is None or s["sim_time_s"] < probe_done),
           "probe_done": probe_done is not None, "errors": {}}
    truth = {"heavy": draw["heavy_kg"], "light": draw["light_kg"]}
    for box, by_method in s["mass_estimates_by_method"].items():
        out["errors"][box] = {m: (None if by_method[m]["mass_kg"] is None
                                  else by_method[m]["mass_kg"] / truth[box] - 1.0)
                              for m in ESTIMATORS}
    fq = s["force_estimate"]
    out["force_mae_n"] = {k: v["mae_n"] for k, v in fq.items() if isinstance(v, dict)}
    out["force_corr"] = {k: v["correlation_xy"] for k, v in fq.items() if isinstance(v, dict)}
    out["best_gamma"] = fq.get("best_gamma")
    return out


def main() -> None:
    """Run the sweep and print one line per run and the aggregate figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    jobs = [(i, _draw(rng)) for i in range(args.runs)]
    results = []
    with ProcessPoolExecutor(args.workers) as pool:
        for r in pool.map(_run, jobs):
            results.append(r)
            errs = " ".join(f"{b}:{m}={e:+.0%}" if e is not None else f"{b}:{m}=n/a"
                            for b, by in r["errors"].items() for m, e in by.items())
            print(f"run {r['run']:2d} heavy {r['heavy_kg']:5.1f} light {r['light_kg']:5.1f} "
                  f"{'L' if r['heavy_left'] else 'R'} mu {r['mu_heavy']:.2f}/{r['mu_light']:.2f} "
                  f"{r['status']:8} order {'ok ' if r['order_right'] else 'BAD'} {errs}",
                  flush=True)
    n = len(results)
    print(f"\nruns {n}; priority order right in {sum(r['order_right'] for r in results)}/{n}; "
          f"fell while probing {sum(r['fell_while_probing'] for r in results)}/{n}; "
          f"probing finished {sum(r['probe_done'] for r in results)}/{n}")
    for m in ESTIMATORS:
        errs = [abs(r["errors"][b][m]) for r in results for b in r["errors"]
                if r["errors"][b][m] is not None]
        known = len(errs)
        med = statistics.median(errs) if errs else float("nan")
        print(f"{m:8} median |relative error| {med:.1%} over {known} estimates")
    for part in ("centroidal", "impedance", "paper_blend", "inverse_dynamics"):
        maes = [r["force_mae_n"][part] for r in results if part in r["force_mae_n"]]
        corr = [c for r in results if part in r["force_corr"] for c in r["force_corr"][part]
                if c is not None]
        if maes:
            print(f"force {part:16} median MAE {statistics.median(maes):5.1f} N, "
                  f"median correlation (x and y) {statistics.median(corr):.2f}")
    gammas = [r["best_gamma"] for r in results if r["best_gamma"] is not None]
    if gammas:
        print(f"best paper blend weight gamma: median {statistics.median(gammas):.2f} "
              f"(range {min(gammas):.2f}-{max(gammas):.2f})")


if __name__ == "__main__":
    main()
