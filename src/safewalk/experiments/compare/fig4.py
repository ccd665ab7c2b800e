"""The paper's Figure 4 from the runs of a comparison.

(a, b) snapshots of the baseline and of the proposed method, (c) pelvis paths with the boxes
and their safety disks, (d) step lengths, (e) base yaw, (f) barrier values h per box.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from safewalk.experiments.compare.tables import PAPER_RESULTS, MethodResult, is_paper, ranked_boxes
from safewalk.io import atomic_write_bytes
from safewalk.methods import METHOD_NAMES
from safewalk.scenario import Scenario

__all__ = ["load_log", "plot_fig4", "probing_span"]

# The proposed method of Fig. 4b, and the method shown when it is not available.
PROPOSED_METHOD, PROPOSED_FALLBACK = "cbf-dob", "cbf"
SNAPSHOT_GAP = 6  # white space between the frames of a strip [px]
FIG_WIDTH = 16.0  # Figure 4 width [in]
# The paper's colours in Fig. 4: baseline green, cbf blue, cbf-dob red.
COLOURS = {"baseline": "tab:green", "cbf": "tab:blue", "cbf-dob": "tab:red"}


def load_log(out_dir: Path, method: str) -> dict[str, np.ndarray]:
    """Every array of ``out_dir/<method>/log.npz``, read into memory."""
    with np.load(out_dir / method / "log.npz") as log:
        return {key: log[key] for key in log.files}


def plot_fig4(scenario: Scenario, results: Sequence[MethodResult], path: Path) -> None:
    """Draw the paper's Figure 4 from the runs in ``path``'s folder and write it (PNG).

    Args:
        scenario: The scenario compared.
        results: Every method's result (unavailable ones are named in the panels' titles).
        path: Destination ``.png``; each run's ``log.npz`` is read from ``<folder>/<method>``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from safewalk.analysis.render import snapshot_strip

    runs = [r for r in results if r.available]
    logs = {r.method: load_log(path.parent, r.method) for r in runs}
    missing = [r.method for r in results if not r.available]
    by_method = {r.method: r for r in results}
    proposed = by_method[PROPOSED_METHOD]
    if not proposed.available:
        proposed = by_method[PROPOSED_FALLBACK]
    strips = [snapshot_strip(r.snapshots, "row", gap=SNAPSHOT_GAP) if r.snapshots else None
              for r in (by_method["baseline"], proposed)]
    aspect = next((s.shape[1] / s.shape[0] for s in strips if s is not None), 6.7)
    # Layout in inches, top down: title, strips (a) and (b) across the width, (c) and (d) with
    # their legends below them, then (e) and the three (f) panels.
    width, left, right = FIG_WIDTH, 0.9, 0.3
    strip_h = (width - left - right) / aspect
    tops = {"a": 0.95, "b": 0.95 + strip_h + 0.55}
    tops["c"] = tops["b"] + strip_h + 0.75
    tops["e"] = tops["c"] + 4.2 + 1.75
    height = tops["e"] + 3.2 + 0.65
    fig = plt.figure(figsize=(width, height))

    def axes(x: float, top: float, w: float, h: float) -> Any:
        return fig.add_axes((x / width, 1.0 - (top + h) / height, w / width, h / height))

    _snapshot_panel(axes(left, tops["a"], width - left - right, strip_h),
                    by_method["baseline"], strips[0], "(a) baseline")
    _snapshot_panel(axes(left, tops["b"], width - left - right, strip_h), proposed, strips[1],
                    f"(b) proposed method, {proposed.method}"
                    + (f" ({PROPOSED_METHOD} not available)"
                       if proposed.method != PROPOSED_METHOD else ""))
    _path_panel(axes(left, tops["c"], 9.4, 4.2), scenario, runs, logs)
    step_h = (4.2 - 2 * 0.12) / len(METHOD_NAMES)
    step_axes = [axes(11.2, tops["c"] + k * (step_h + 0.12), width - 11.2 - right, step_h)
                 for k in range(len(METHOD_NAMES))]
    for ax in step_axes[1:]:
        ax.sharex(step_axes[0])
        ax.sharey(step_axes[0])
    _step_panel(step_axes, results, logs, scenario)
    panel_w = (width - left - right - 3 * 0.75) / 4
    _yaw_panel(axes(left, tops["e"], panel_w, 3.2), runs, logs, scenario)
    h_axes = [axes(left + (k + 1) * (panel_w + 0.75), tops["e"], panel_w, 3.2)
              for k in range(len(METHOD_NAMES))]
    _barrier_panels(h_axes, results, logs, scenario)
    title = f"Simulation results on scenario '{scenario.name}' (cf. the paper's Fig. 4)"
    if missing:
        title += f"; not available: {', '.join(missing)}"
    fig.suptitle(title, fontsize=15, y=1.0 - 0.25 / height)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def _snapshot_panel(ax: Any, result: MethodResult, strip: np.ndarray | None, title: str) -> None:
    ax.set_axis_off()
    if strip is None:
        missing = "no snapshots" if result.available else "not available"
        ax.text(0.5, 0.5, f"{result.method}: {missing}", ha="center", va="center",
                transform=ax.transAxes, fontsize=14)
        ax.set_title(title, loc="left", fontsize=13)
        return
    ax.imshow(strip)
    width = result.snapshots[0].shape[1]
    for k, (t, label) in enumerate(zip(result.snapshot_times, result.snapshot_labels,
                                       strict=True)):
        caption = f"t = {t:.1f} s" + (f": {label}" if label else "")
        ax.text(k * (width + SNAPSHOT_GAP) + 8, 10, caption, ha="left", va="top",
                fontsize=11, bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none",
                                   "pad": 2})
    ax.set_title(f"{title}: {result.summary.get('status')}; snapshots along the run, tracking "
                 "camera", loc="left", fontsize=13)


def _box_outline(x: float, y: float, yaw: float, size: Sequence[float]) -> np.ndarray:
    half = 0.5 * np.asarray(size[:2])
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * half
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _path_panel(ax: Any, scenario: Scenario, runs: Sequence[MethodResult],
                logs: Mapping[str, Mapping[str, np.ndarray]]) -> None:
    from matplotlib.patches import Circle, Polygon

    margins = next((r.summary.get("barrier_margins_m2") for r in runs), None) or {}
    for k, o in enumerate(scenario.obstacles):
        outline = _box_outline(*o.position, o.yaw, o.size)
        ax.add_patch(Polygon(outline, closed=True, facecolor="0.8", edgecolor="0.3",
                             label="boxes at the start" if k == 0 else None))
        ax.text(o.position[0], o.position[1], f"{o.name}\n{o.mass_kg:g} kg", ha="center",
                va="center", fontsize=9)
        margin = margins.get(o.name)
        if margin is not None:
            radius = math.sqrt(margin["radius_m"] ** 2 + margin["zeta_robot"])
            ax.add_patch(Circle(o.position, radius, fill=False, ls="--", color="0.35",
                                label="safety disk h = 0 (at the start)" if k == 0 else None))
    for k, wall in enumerate(scenario.walls):
        ax.add_patch(Polygon(_box_outline(*wall.position, wall.yaw, wall.size), closed=True,
                             facecolor="0.45", edgecolor="0.2",
                             label="walls" if k == 0 else None))
    for r in runs:
        colour = COLOURS[r.method]
        route = (r.summary.get("route") or {}).get("waypoints") or []
        if route:
            corners = np.array(route)
            ax.plot(corners[:, 0], corners[:, 1], "D", color=colour, ms=5, mfc="none",
                    label=f"{r.method} route corners (last replan)")
        pelvis = logs[r.method]["pelvis"]
        ax.plot(pelvis[:, 0], pelvis[:, 1], color=colour, lw=1.6, label=f"{r.method} pelvis")
        for k, o in enumerate(scenario.obstacles):
            x, y, yaw = r.final_boxes[k]
            outline = _box_outline(x, y, yaw, o.size)
            ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=1.2, ls=":")
        if r.summary.get("status") == "fell":
            ax.plot(pelvis[-1, 0], pelvis[-1, 1], "X", color=colour, ms=11, mec="k",
                    label=f"{r.method} fell")
    ax.plot([], [], ":", color="0.4", label="boxes at the end (dotted, method colour)")
    goal = scenario.goal
    tolerance = scenario.controller.navigation.goal_tolerance
    ax.add_patch(Circle(goal, tolerance, fill=False, color="k", lw=1))
    ax.plot(*goal, "*", color="gold", mec="k", ms=16, label="goal (with tolerance)")
    ax.plot(*scenario.start, "o", color="w", mec="k", ms=8, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4,
              frameon=False)
    ax.set_title("(c) floating-base (pelvis) position in the x-y plane", loc="left")


def probing_span(log: Mapping[str, np.ndarray], summary: Mapping[str, Any]
                  ) -> tuple[float, float] | None:
    """Start and end of the probing phase [s], None when the run did not probe."""
    if not np.any(log["probe_box"] >= 0):
        return None
    end = summary.get("probe_done_time_s")
    return float(log["t"][0]), float(end if end is not None else log["t"][-1])


def _step_panel(axes: Sequence[Any], results: Sequence[MethodResult],
                logs: Mapping[str, Mapping[str, np.ndarray]], scenario: Scenario) -> None:
    """(d): one strip per method, sharing the axes, so the three step series do not overlap."""
    for k, (ax, r) in enumerate(zip(axes, results, strict=True)):
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(r.method, color=COLOURS[r.method], fontweight="bold")
        if k < len(axes) - 1:
            ax.tick_params(labelbottom=False)
        if not r.available:
            ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes)
            continue
        span = probing_span(logs[r.method], r.summary)
        if span is not None:
            ax.axvspan(*span, color="0.88", label="probing")
        colour = COLOURS[r.method]
        if len(r.steps):
            ax.plot(r.steps[:, 0], r.steps[:, 1], "o-", color=colour, ms=2.5, lw=0.6)
            best = int(np.argmax(np.abs(r.steps[:, 1])))
            ax.plot(r.steps[best, 0], r.steps[best, 1], "*", color=colour, mec="k", ms=12,
                    label=f"max {abs(r.steps[best, 1]):.3f} m")
        if is_paper(scenario) and "max_step_length_x_m" in PAPER_RESULTS[r.method]:
            value = PAPER_RESULTS[r.method]["max_step_length_x_m"]
            ax.axhline(value, color=colour, ls="--", lw=1.2, label=f"paper's max {value} m")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper right", ncol=3, framealpha=0.85)
    lengths = [abs(v) for r in results if r.available for v in r.steps[:, 1]]
    paper = [float(v["max_step_length_x_m"]) for v in PAPER_RESULTS.values()
             if is_paper(scenario) and "max_step_length_x_m" in v]
    top = max([0.1, *lengths, *paper])
    # Head room above the largest step for the legends.
    axes[0].set_ylim(-0.6 * top, 1.75 * top)
    axes[-1].set_xlabel("touchdown time [s]")
    axes[0].set_title("(d) step length of the swing foot along x [m]", loc="left")


def _yaw_panel(ax: Any, runs: Sequence[MethodResult],
               logs: Mapping[str, Mapping[str, np.ndarray]], scenario: Scenario) -> None:
    for r in runs:
        log = logs[r.method]
        colour = COLOURS[r.method]
        ax.plot(log["t"], log["yaw"], color=colour, lw=0.5, alpha=0.3)
        # A one-second running mean: the per-step sway hides the trend otherwise.
        n = max(1, round(1.0 / float(np.median(np.diff(log["t"])))))
        if len(log["t"]) > n:
            mean = np.convolve(log["yaw"], np.ones(n) / n, mode="valid")
            ax.plot(log["t"][n // 2:n // 2 + len(mean)], mean, color=colour, lw=1.8,
                    label=f"{r.method} (max error "
                    f"{r.summary.get('yaw_error_max_rad', math.nan):.2f} rad)")
    ax.axhline(scenario.start_yaw, color="k", ls="--", lw=1, label="reference heading")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("base yaw [rad]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("(e) base yaw (thin: raw, thick: 1 s mean)", loc="left")


def _barrier_panels(axes: Sequence[Any], results: Sequence[MethodResult],
                    logs: Mapping[str, Mapping[str, np.ndarray]], scenario: Scenario) -> None:
    ranked = ranked_boxes(scenario)
    styles = ["-", "--", "-.", ":"]
    lows = [float(np.nanmin(log["h"])) for log in logs.values() if log["h"].size]
    bottom = min([-0.3, *(1.15 * low for low in lows)])
    top = 1.5  # h grows with the squared distance: the panels zoom on the region near h = 0
    for k, (ax, r) in enumerate(zip(axes, results, strict=True)):
        ax.set_title(f"(f) barrier h per box, {r.method}" if k == 0 else f"h, {r.method}",
                     loc="left")
        ax.set_xlabel("time [s]")
        if k == 0:
            ax.set_ylabel("h [m$^2$], zoomed near 0")
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom, top)
        if not r.available:
            ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes)
            continue
        log = logs[r.method]
        names = [str(n) for n in log["box_names"]]
        span = probing_span(log, r.summary)
        if span is not None:
            ax.axvspan(*span, color="0.88", label="probing (touches boxes)")
        for rank, name in enumerate(ranked):
            column = names.index(name)
            label = f"h{rank + 1} ({name})"
            ax.plot(log["t"], log["h"][:, column], color=COLOURS[r.method], ls=styles[rank % 4],
                    lw=1.3, label=label)
        ax.axhline(0.0, color="k", lw=1.0, label="h = 0")
        ax.legend(fontsize=8, loc="upper right")
