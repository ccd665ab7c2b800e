"""The paper's Figure 5: box masses estimated from growing numbers of contact samples.

``estimate_masses`` runs one episode with probing on, then re-estimates each box's mass from the
first n samples of its contact window for n in the paper's 1000, 2000 and 3000 (or, when the
contact gave fewer, a third, two thirds and all of them), with each estimator.
``estimates_from_episode`` does the same from any episode that probed (``safewalk compare`` uses
its cbf run), and ``plot_fig5`` draws them beside the true masses. Used by ``safewalk estimate``.
"""

from __future__ import annotations

import pathlib
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from safewalk.estimation.mass import ESTIMATORS
from safewalk.estimation.subsample import subsample_counts
from safewalk.io import atomic_write_bytes, atomic_write_json
from safewalk.scenario import Scenario

if TYPE_CHECKING:
    from safewalk.runner import Episode

PAPER_COUNTS = (1000, 2000, 3000)
# Zero-phase smoothing of the recorded signals before the fit [Hz] (force and velocity alike).
SMOOTHING_HZ = 20.0


def _counts(available: int) -> tuple[int, ...]:
    if available >= PAPER_COUNTS[-1]:
        return PAPER_COUNTS
    return tuple(max(1, round(available * k / 3)) for k in (1, 2, 3))


def estimate_masses(scenario: Scenario, seed: int = 0) -> dict[str, Any]:
    """Probe the scenario's boxes and estimate their masses by sample count and estimator.

    Args:
        scenario: A scenario with boxes; probing is switched on for this run.
        seed: Random seed (perception noise).

    Returns:
        JSON-ready results: per box the true mass, sample count and, per estimator, the
        estimates at each count, plus the run's summary.
    """
    from safewalk.runner import Episode

    cfg = scenario.controller
    probing = replace(scenario, controller=replace(cfg, probe=replace(cfg.probe, enabled=True)))
    episode = Episode(probing, seed=seed)
    return estimates_from_episode(episode, episode.run())


def estimates_from_episode(episode: Episode, summary: dict[str, Any]) -> dict[str, Any]:
    """Fig. 5 results from the contact samples of an episode that has run (and probed).

    Args:
        episode: The finished episode; without probing, every box has no samples.
        summary: Its summary (``Episode.run``'s return value).

    Returns:
        As :func:`estimate_masses`.
    """
    scenario = episode.scenario
    report = episode.controller.report()
    boxes: dict[str, Any] = {}
    for i, obstacle in enumerate(scenario.obstacles):
        window = report.windows[i] if report is not None else None
        n = len(window) if window is not None else 0
        entry: dict[str, Any] = {"true_mass_kg": obstacle.mass_kg, "friction": obstacle.friction,
                                 "n_samples": n, "estimates": {}}
        if window is not None and n:
            counts = _counts(n)
            entry["counts"] = list(counts)
            for method in ESTIMATORS:
                subs = subsample_counts(window, obstacle.friction, counts, method,
                                        cutoff_hz=SMOOTHING_HZ)
                entry["estimates"][method] = [
                    {"requested": s.requested, "used": s.used, "mass_kg": s.estimate.mass_kg,
                     "std_kg": s.estimate.std_kg,
                     "relative_error": (None if s.estimate.mass_kg is None
                                        else s.estimate.mass_kg / obstacle.mass_kg - 1.0)}
                    for s in subs]
        boxes[obstacle.name] = entry
    return {"scenario": scenario.name, "seed": episode.seed, "boxes": boxes,
            "priority": summary["priority"], "status": summary["status"],
            "force_estimate": summary["force_estimate"], "summary": summary}


def plot_fig5(result: dict[str, Any], path: pathlib.Path) -> None:
    """Mass estimates by sample count and estimator, true masses as dashed lines (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    names = list(result["boxes"])
    fig, axes = plt.subplots(1, len(ESTIMATORS), figsize=(4.2 * len(ESTIMATORS), 3.6),
                             sharey=True)
    colours = dict(zip(names, ("tab:red", "tab:blue", "tab:green", "tab:orange"), strict=False))
    for ax, method in zip(np.atleast_1d(axes), ESTIMATORS, strict=True):
        for k, name in enumerate(names):
            box = result["boxes"][name]
            ax.axhline(box["true_mass_kg"], color=colours[name], ls="--", lw=1,
                       label=f"{name} true")
            points = box["estimates"].get(method, [])
            xs = np.arange(len(points)) + (k - 0.5 * (len(names) - 1)) * 0.15
            ms = [p["mass_kg"] if p["mass_kg"] is not None else np.nan for p in points]
            es = [p["std_kg"] if p["std_kg"] is not None else 0.0 for p in points]
            ax.errorbar(xs, ms, yerr=es, fmt="o", color=colours[name], capsize=3,
                        label=f"{name} estimate ({box['n_samples']} samples)")
        all_counts = [tuple(b["counts"]) for b in result["boxes"].values() if "counts" in b]
        if all_counts and all(c == PAPER_COUNTS for c in all_counts):
            labels = [str(c) for c in PAPER_COUNTS]
            ax.set_xlabel("contact samples used")
        else:  # fewer samples than the paper's: thirds of each box's own window
            labels = ["first third", "two thirds", "all"]
            ax.set_xlabel("share of the box's contact samples used")
        ax.set_xticks(range(3))
        ax.set_xticklabels(labels)
        ax.set_title(f"{method} estimator")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("estimated mass [kg]")
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="best")
    fig.suptitle("Box mass estimates from the robot's probing contacts (cf. the paper's Fig. 5)")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def write_estimation(result: dict[str, Any], out_dir: pathlib.Path) -> None:
    """Write ``estimation.json`` and ``fig5.png`` into ``out_dir`` (atomically)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out_dir / "estimation.json", result)
    plot_fig5(result, out_dir / "fig5.png")
