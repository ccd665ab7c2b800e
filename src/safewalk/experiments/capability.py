"""The closed-loop push-capability study behind ``safewalk capability``.

How hard a box can the walking gait push aside? Each sample is one episode of the paper's
layout in which the lighter box has a prescribed slide force F = μ m g: the robot (``cbf``,
probing off, both masses known through a fixed priority, detours off) walks to the goal, and
the safety filter, holding the heavier box (30 kg) hard, makes it push the lighter one out of
the way. Per force, ``n`` draws vary the side of the lighter box, its μ (0.3–0.6, its mass
then F / (μ g)) and the boxes' positions (±5 cm). The capability is the largest force of the
grid up to which no run fell; its resolution is the grid step (the true limit lies between it
and the next force), reported with each force's outcome counts and 95 % intervals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from safewalk.experiments.pool import WorkerPool
from safewalk.experiments.sweep.report import wilson_interval
from safewalk.geometry import GRAVITY
from safewalk.scenario import Obstacle, Scenario, load_scenario

HEAVY_KG = 30.0  # the box held hard: never pushed [kg]
DURATION_S = 30.0  # walk, push and reach the goal without probing [s]


def scenario_for(base: Scenario, force_n: float, seed: int) -> Scenario:
    """The paper's layout with a lighter box that slides at ``force_n`` [N] (draw ``seed``)."""
    rng = np.random.default_rng([seed, 11])
    side = 1.0 if rng.random() < 0.5 else -1.0
    friction = float(rng.uniform(0.3, 0.6))
    jitter = rng.uniform(-0.05, 0.05, size=4)
    heavy = Obstacle("heavy", (1.0 + jitter[0], -side * 0.4 + jitter[1]), (0.3, 0.3, 0.3),
                     HEAVY_KG, 0.5)
    light = Obstacle("light", (1.0 + jitter[2], side * 0.4 + jitter[3]), (0.3, 0.3, 0.3),
                     force_n / (friction * GRAVITY), friction)
    cfg = base.controller
    controller = replace(cfg, safety=replace(cfg.safety, priority=("heavy", "light")),
                         route=replace(cfg.route, enabled=False))
    return replace(base, name="capability", obstacles=(heavy, light), pushes=(), walls=(),
                   duration_s=DURATION_S, stop_after_goal_s=1.0, controller=controller)


def run_sample(base: Scenario, force_n: float, seed: int) -> dict[str, Any]:
    """Run one sample; return its force, seed, status and how far the lighter box moved."""
    from safewalk.runner import Episode

    summary = Episode(scenario_for(base, force_n, seed), method="cbf", seed=seed,
                      probing=False).run()
    return {"force_n": force_n, "seed": seed, "status": summary["status"],
            "light_moved_m": summary["obstacle_displacement_m"]["light"],
            "detail": summary["status_detail"]}


def study(forces: Sequence[float], n: int = 4, seed: int = 0, workers: int = 1,
          base: Scenario | None = None) -> dict[str, Any]:
    """Run ``n`` draws at each slide force and find the push capability.

    Args:
        forces: Slide forces of the lighter box to try [N], > 0.
        n: Draws per force.
        seed: First seed; the draws at each force use seed … seed+n−1.
        workers: Processes.
        base: Scenario whose controller is studied (default: the built-in ``paper``).

    Returns:
        The report: per force the counts of each status and the fall and reach rates with
        95 % Wilson intervals; ``capability_n`` (the largest force up to which nothing fell,
        None if the smallest force already fell), ``next_force_n`` (the first force at which a
        run fell, None if none did) and every run.
    """
    base = base if base is not None else load_scenario("paper")
    forces = sorted(float(f) for f in forces)
    jobs = [(f, s) for f in forces for s in range(seed, seed + n)]
    if workers <= 1:
        runs = [run_sample(base, f, s) for f, s in jobs]
    else:
        with WorkerPool(workers) as pool:
            handles = [pool.submit(run_sample, base, f, s) for f, s in jobs]
            runs = [h.result() for h in handles]
    table = []
    capability: float | None = None
    first_fall: float | None = None
    for force in forces:
        statuses = [r["status"] for r in runs if r["force_n"] == force]
        falls = statuses.count("fell")
        reached = statuses.count("reached")
        table.append({"force_n": force, "runs": len(statuses),
                      "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
                      "fall_rate": falls / len(statuses),
                      "fall_ci95": list(wilson_interval(falls, len(statuses))),
                      "reach_rate": reached / len(statuses),
                      "reach_ci95": list(wilson_interval(reached, len(statuses)))})
        if falls and first_fall is None:
            first_fall = force
        if first_fall is None:
            capability = force
    return {"capability_n": capability, "next_force_n": first_fall, "forces": table,
            "draws_per_force": n, "seed": seed, "heavier_box_kg": HEAVY_KG, "runs": runs}
