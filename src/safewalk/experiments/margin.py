"""The closed-loop margin study behind ``safewalk margin`` (sizes ζ of the CBFs from data).

Each sample is one episode of the walking robot, driven by the CBF safety planner, past a single
box: the box's position, the goal's lateral offset and the speed limit (within the navigation
bounds) are drawn at random. Every log tick records the pelvis and planner distances to the
box centre and the true gap between the robot's low geometry and the box's circumscribed
cylinder (``world.truth``, ground truth, never seen by the controller) and whether the
planner approaches the box;
``safety.margin.fit_margin`` turns them into the robot extent d and the tracking margin e of
``controller.safety``. Fresh draws, run with the fitted values, validate them: the body must
never reach into a cylinder, over whole runs; if it does, the extent grows by the intrusion and
another set of fresh draws is run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from safewalk.experiments.pool import WorkerPool
from safewalk.safety.cbf import footprint_radius
from safewalk.safety.margin import MarginFit, fit_margin
from safewalk.scenario import Obstacle, Scenario, load_scenario

BOX_SIZE = (0.3, 0.3, 0.3)  # the paper's cubes [m]
BOX_MASS = 15.0  # the heavy box: touched, it barely moves [kg]
DURATION = 12.0  # long enough to walk past the box at the slowest speed [s]


@dataclass(frozen=True)
class MarginDraw:
    """One random sample of the study.

    Attributes:
        seed: The draw's seed.
        box: Box centre x, y [m].
        goal_y: Lateral offset of the goal at x = 3 m [m].
        speed_max: Speed limit of the navigation (and the planner) [m/s].
    """

    seed: int
    box: tuple[float, float]
    goal_y: float
    speed_max: float


def draw(seed: int) -> MarginDraw:
    """Draw a sample (reproducible from the seed).

    The box is 1.0–1.4 m ahead within ±0.35 m of the straight path, the goal within ±0.3 m
    laterally, the speed limit 0.2–0.5 m/s.
    """
    rng = np.random.default_rng([seed, 7])
    return MarginDraw(seed, (float(rng.uniform(1.0, 1.4)), float(rng.uniform(-0.35, 0.35))),
                      float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.2, 0.5)))


def scenario_for(base: Scenario, sample: MarginDraw) -> Scenario:
    """The base scenario with one box, the goal and speed limit of ``sample``."""
    cfg = base.controller
    box = Obstacle(name="box", position=sample.box, size=BOX_SIZE, mass_kg=BOX_MASS,
                   friction=0.5)
    return replace(base, name="margin", obstacles=(box,), pushes=(), duration_s=DURATION,
                   goal=(3.0, sample.goal_y),
                   controller=replace(cfg, navigation=replace(cfg.navigation,
                                                              speed_max=sample.speed_max)))


def run_sample(base: Scenario, sample: MarginDraw) -> dict[str, Any]:
    """Run one sample; return its distance and clearance series and the run's status."""
    from safewalk.runner import Episode

    episode = Episode(scenario_for(base, sample), method="cbf", seed=sample.seed, probing=False)
    summary = episode.run()
    log = episode.log
    pelvis = np.asarray(log["pelvis"])[:, :2]
    planner = np.asarray(log["planner"])[:, :2]
    centre = np.asarray(log["boxes"])[:, :2]
    planner_velocity = np.asarray(log["planner"])[:, 2:4]
    return {
        # ḣ = 2 (φ − B)ᵀ φ̇ ≤ 0 (the box is at rest unless touched).
        "approaching": np.einsum("ij,ij->i", planner - centre, planner_velocity) <= 0.0,
        "seed": sample.seed,
        "status": summary["status"],
        "pelvis_distance": np.linalg.norm(pelvis - centre, axis=1),
        "planner_distance": np.linalg.norm(planner - centre, axis=1),
        "clearance": np.asarray(log["clearance"])[:, 0],
    }


def _run_all(base: Scenario, seeds: Sequence[int], workers: int) -> list[dict[str, Any]]:
    samples = [draw(s) for s in seeds]
    if workers <= 1:
        return [run_sample(base, s) for s in samples]
    with WorkerPool(workers) as pool:
        jobs = [pool.submit(run_sample, base, sample) for sample in samples]
        return [job.result() for job in jobs]


def study(n: int = 16, n_validate: int = 8, seed: int = 0, workers: int = 1,
          near: float = 0.25, approach_only: bool = True, max_rounds: int = 3,
          base: Scenario | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Fit the margin on ``n`` samples and validate it on ``n_validate`` fresh ones.

    Args:
        n: Fitting samples.
        n_validate: Validation samples, run with the fitted extent and tracking margin.
        seed: First seed; fitting uses seed … seed+n−1, validation the next n_validate.
        workers: Processes.
        near: Clearance below which samples enter the fit [m].
        approach_only: Fit only on samples where the planner approaches the box
            (``safety.margin``); validation always checks whole runs.
        max_rounds: Validation rounds at most; after a round in which the body reached into
            a cylinder, the extent grows by the intrusion and fresh draws are run.
        base: Scenario whose controller is studied (default: the built-in ``flat``).

    Returns:
        The report (the fit, the values to ship, the validation's smallest clearance and
        statuses) and the raw samples (fit and validation series, concatenated).
    """
    base = base if base is not None else load_scenario("flat")
    radius = footprint_radius(BOX_SIZE[:2])
    runs = _run_all(base, range(seed, seed + n), workers)
    cat = {k: np.concatenate([r[k] for r in runs])
           for k in ("pelvis_distance", "planner_distance", "clearance", "approaching")}
    fit: MarginFit = fit_margin(cat["pelvis_distance"], cat["planner_distance"], radius,
                                cat["clearance"],
                                cat["approaching"] if approach_only else None, near=near)
    safety = replace(base.controller.safety, extent=round(fit.extent, 3),
                     tracking_margin=round(fit.tracking_margin, 3))
    rounds: list[dict[str, Any]] = []
    next_seed = seed + n
    for _ in range(max_rounds):
        checked = replace(base, controller=replace(base.controller, safety=safety))
        validation = _run_all(checked, range(next_seed, next_seed + n_validate), workers)
        next_seed += n_validate
        worst = float(min(np.min(r["clearance"]) for r in validation))
        rounds.append({"extent_m": safety.extent, "tracking_margin_m": safety.tracking_margin,
                       "min_clearance_m": worst,
                       "statuses": [r["status"] for r in validation]})
        if worst >= 0.0:
            break
        # The body reached into a cylinder: widen the extent by the intrusion (plus 1 cm)
        # and validate again on fresh draws.
        safety = replace(safety, extent=round(safety.extent - worst + 0.01, 3))
    reach = safety.extent + safety.tracking_margin
    samples = {f"fit_{k}": v for k, v in cat.items()}
    samples.update({f"validation_{k}": np.concatenate([r[k] for r in validation])
                    for k in cat})
    report = {
        "fit": {"extent_m": fit.extent, "tracking_margin_m": fit.tracking_margin,
                "n_samples": fit.n_samples, "near_m": near, "approach_only": approach_only,
                "reach_quantiles_p50_p90_p99_m": list(fit.reach_quantiles),
                "planner_reach_quantiles_p50_p90_p99_m": list(fit.planner_reach_quantiles)},
        "studied_with": {"extent_m": base.controller.safety.extent,
                         "tracking_margin_m": base.controller.safety.tracking_margin},
        "fit_statuses": [r["status"] for r in runs],
        "ship": {"extent_m": safety.extent, "tracking_margin_m": safety.tracking_margin,
                 "zeta_paper_box_m2": reach * (2 * radius + reach),
                 "safe_distance_paper_box_m": radius + reach},
        "validated": rounds[-1]["min_clearance_m"] >= 0.0,
        "validation_rounds": rounds,
    }
    return report, samples
