"""The comparison against the paper: its reported values, the table, JSON and markdown.

:data:`PAPER_RESULTS` is what the paper reports for its scenario; :func:`format_table` puts each
run's metrics beside it (for the paper scenario only), :func:`json_row` is one method's record
of ``comparison.json`` and :func:`markdown` the text of ``comparison.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from safewalk.experiments.compare.jobs import ESTIMATION_METHOD, VIDEO_TAIL_S, VideoOptions
from safewalk.scenario import Scenario

__all__ = ["JSON_FIELDS", "PAPER_MASS_NOTE", "PAPER_RESULTS", "MethodResult", "format_table",
           "is_paper", "json_row", "markdown", "ranked_boxes"]

PAPER_RESULTS: dict[str, dict[str, Any]] = {
    "baseline": {"status": "fell", "note": "falls after colliding with the heavy box",
                 "h1": "< 0", "h2": "< 0"},
    "cbf": {"status": "reached", "note": "avoids the heavy box, kicks the light one aside",
            "h1": "> 0", "h2": "may be < 0", "max_step_length_x_m": 0.124,
            "yaw_error_rad": 0.17, "light_box": "kicked aside"},
    "cbf-dob": {"status": "reached", "note": "avoids the heavy box, kicks the light one aside",
                "h1": "> 0", "h2": "may be < 0", "max_step_length_x_m": 0.295,
                "yaw_error_rad": 0.01, "light_box": "kicked aside"},
}
"""What Lee, Dai, Kim, Ames report for the paper scenario (text of Sec. IV and Figs. 4, 5).

``h1`` is the barrier of the heavier box (the highest priority), ``h2`` that of the lighter one.
The paper gives one "tracking error in base yaw orientation" per method without saying whether
it is a maximum or an RMS; the table puts it beside both. Fig. 5: the mass estimates were off in
value but right in order.
"""
PAPER_MASS_NOTE = "off in value, right in order"


@dataclass
class MethodResult:
    """One method's run, as the comparison reports it.

    Attributes:
        method: ``baseline``, ``cbf`` or ``cbf-dob``.
        available: False when the method is not implemented in this version.
        reason: Why it is not available.
        summary: The run's ``summary.json`` content.
        steps: Per completed step: touchdown time [s], step length along the heading [m] and
            the landing foot's x, y [m], shape (n, 4).
        final_boxes: Each box's final x, y [m] and yaw [rad], shape (n_boxes, 3).
        video_end_s: Simulated time at which the video stops [s].
        snapshot_times: Simulated times of the snapshots [s].
        snapshot_labels: What each snapshot shows ("start", "closest to light", ...).
        snapshots: The snapshot frames (RGB), in time order.
        timing: Wall-clock seconds of the run's ``simulate`` and ``render`` jobs.
    """

    method: str
    available: bool
    reason: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    steps: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    final_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    video_end_s: float = 0.0
    snapshot_times: list[float] = field(default_factory=list)
    snapshot_labels: list[str] = field(default_factory=list)
    snapshots: list[np.ndarray] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)


def is_paper(scenario: Scenario) -> bool:
    """Whether the paper's values apply: the scenario is the paper's (by name)."""
    return scenario.name == "paper"


def ranked_boxes(scenario: Scenario) -> list[str]:
    """Box names by true mass, heaviest first: the paper's h1, h2, … order."""
    return [o.name for o in sorted(scenario.obstacles, key=lambda o: -o.mass_kg)]


JSON_FIELDS = ("status", "time_to_goal_s", "goal_error_m", "min_h", "min_h_probing",
               "max_step_length_x_m", "yaw_error_max_rad", "yaw_error_rms_rad",
               "mass_estimates_kg", "true_masses_kg", "priority", "obstacle_displacement_m",
               "saturation_fraction", "real_time_factor", "probe_done_time_s", "sim_time_s",
               "n_steps")


def json_row(row: MethodResult, scenario: Scenario) -> dict[str, Any]:
    """One method's record of ``comparison.json``: :data:`JSON_FIELDS`, files, paper values."""
    out: dict[str, Any] = {"method": row.method, "available": row.available}
    if not row.available:
        out["status"] = "not available"
        out["reason"] = row.reason
    else:
        out.update({key: row.summary.get(key) for key in JSON_FIELDS})
        out["video"] = f"video_{row.method}.mp4"
        out["video_end_s"] = row.video_end_s
        out["run_dir"] = row.method
        out["job_wall_time_s"] = row.timing
    if is_paper(scenario):
        out["paper"] = PAPER_RESULTS[row.method]
    return out


_Cell = Callable[[MethodResult], str]  # the text of one method's cell in a table row


def _num(value: Any, fmt: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "n/a"
    return format(value, fmt)


def _table_rows(scenario: Scenario) -> list[tuple[str, _Cell, Callable[[str], str] | None]]:
    """(label, our value, the paper's value) for every row of the comparison table."""
    paper = is_paper(scenario)

    def get(key: str, fmt: str, scale: float = 1.0) -> _Cell:
        def cell(r: MethodResult) -> str:
            value = r.summary.get(key)
            return _num(value * scale if isinstance(value, (int, float)) else value, fmt)
        return cell

    def per_box(key: str, name: str, fmt: str) -> _Cell:
        return lambda r: _num((r.summary.get(key) or {}).get(name), fmt)

    def paper_value(key: str, fmt: str = "") -> Callable[[str], str]:
        def text(method: str) -> str:
            value = PAPER_RESULTS[method].get(key)
            return "" if value is None else format(value, fmt)
        return text

    ranked = ranked_boxes(scenario)
    rows: list[tuple[str, _Cell, Callable[[str], str] | None]] = [
        ("status", lambda r: str(r.summary.get("status")), paper_value("status")),
        ("time to goal [s]", get("time_to_goal_s", ".1f"), None),
        ("final goal error [m]", get("goal_error_m", ".3f"), None),
    ]
    for rank, name in enumerate(ranked, 1):
        h = f"h{rank}" if rank <= 2 else None
        rows.append((f"min h {name} box{f' ({h})' if h else ''} [m^2]",
                     per_box("min_h", name, "+.3f"),
                     paper_value(h) if h else None))
    rows += [
        ("max step length x [m]", get("max_step_length_x_m", ".3f"),
         paper_value("max_step_length_x_m", ".3f")),
        ("yaw error max [rad]", get("yaw_error_max_rad", ".3f"), paper_value("yaw_error_rad")),
        ("yaw error RMS [rad]", get("yaw_error_rms_rad", ".3f"), paper_value("yaw_error_rad")),
    ]
    for name in ranked:
        true = next(o.mass_kg for o in scenario.obstacles if o.name == name)
        rows.append((f"mass {name} est. (true {true:g}) [kg]",
                     per_box("mass_estimates_kg", name, ".1f"), None))
    rows.append(("priority (highest first)",
                 lambda r: " > ".join(r.summary.get("priority") or []) or "n/a", None))
    for name in reversed(ranked):
        light = name == ranked[-1] and len(ranked) > 1
        rows.append((f"{name} box moved [m]", per_box("obstacle_displacement_m", name, ".3f"),
                     paper_value("light_box") if light else None))
    rows += [
        ("probing ended at [s]", get("probe_done_time_s", ".1f"), None),
        ("saturated ticks [%]", get("saturation_fraction", ".2f", 100.0), None),
        ("real-time factor [x]", get("real_time_factor", ".2f"), None),
    ]
    if not paper:
        rows = [(label, cell, None) for label, cell, _ in rows]
    return rows


def format_table(results: Sequence[MethodResult], scenario: Scenario,
                 style: Literal["text", "markdown"] = "text") -> str:
    """The comparison table: one column per method, one row per metric.

    For the paper scenario each cell carries the paper's value beside ours, as ``(paper: …)``.

    Args:
        results: The methods' results, in column order.
        scenario: The scenario compared (its boxes name rows; ``paper`` adds the paper's values).
        style: ``text`` (aligned columns, for the terminal) or ``markdown`` (a pipe table).

    Returns:
        The table, lines joined by newlines (no trailing newline).
    """
    header = ["metric", *(r.method for r in results)]
    body = []
    for label, cell, paper in _table_rows(scenario):
        line = [label]
        for r in results:
            text = cell(r) if r.available else ("not available" if label == "status" else "-")
            if paper is not None and paper(r.method):
                text += f" (paper: {paper(r.method)})"
            line.append(text)
        body.append(line)
    if style == "markdown":
        lines = ["| " + " | ".join(header) + " |",
                 "|" + "|".join(["---"] + [":---:"] * len(results)) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in body]
        return "\n".join(lines)
    widths = [max(len(row[k]) for row in [header, *body]) for k in range(len(header))]
    return "\n".join("  ".join(text.ljust(w) for text, w in zip(row, widths, strict=True))
                     .rstrip() for row in [header, *body])


ROW_HELP = (
    ("status", "reached: the pelvis came within the goal tolerance and the robot was still up "
     "at the end; fell; timeout; diverged."),
    ("time to goal", "simulated time until the pelvis first came within the goal tolerance."),
    ("final goal error", "distance from the pelvis to the goal at the end of the run."),
    ("min h", "smallest barrier value h = |p - c|^2 - (r^2 + zeta) of the true pelvis p and the "
     "box centre c after probing (while probing, the robot touches the boxes on purpose); "
     "h >= 0 means the robot cannot reach the box, h1 belongs to the heavier box."),
    ("max step length x", "longest step along the walking direction."),
    ("yaw error", "pelvis yaw minus the reference heading, max and RMS over the run."),
    ("mass est.", "mass the robot estimated by pushing the box, which sets the priority."),
    ("box moved", "distance between the box's start and end positions."),
    ("probing ended at", "when the robot finished touching the boxes and started for the goal."),
    ("saturated ticks", "share of control ticks with a motor command clipped at its limit."),
    ("real-time factor", "simulated seconds per wall-clock second of the episode."),
)


def markdown(scenario: Scenario, seed: int, rows: Sequence[MethodResult],
             video: VideoOptions) -> str:
    """The text of ``comparison.md``: the table, what each row means, the files written."""
    lines = [f"# Comparison on scenario `{scenario.name}` (seed {seed})", ""]
    if is_paper(scenario):
        lines += ["Each cell: this run's value, then in parentheses the value the paper reports "
                  "(Lee, Dai, Kim, Ames, arXiv 2409.10274, Sec. IV and Fig. 4); the paper's "
                  "yaw tracking error does not say whether it is a maximum or an RMS. Its "
                  f"Fig. 5 mass estimates were {PAPER_MASS_NOTE}.", ""]
    lines += [format_table(rows, scenario, "markdown"), ""]
    lines += [f"- **{name}**: {text}" for name, text in ROW_HELP]
    missing = [r for r in rows if not r.available]
    if missing:
        lines += ["", "Not available in this version:"]
        lines += [f"- `{r.method}`: {r.reason}" for r in missing]
    lines += ["", "## Files", "",
              "- `fig4.png`: the paper's Figure 4, (a) baseline and (b) proposed-method "
              "snapshots from the tracking camera, (c) pelvis paths, boxes and "
              "safety disks, (d) step lengths, (e) base yaw, (f) barrier values h",
              f"- `fig5.png`, `estimation.json`: the paper's Figure 5, mass estimates from the "
              f"{ESTIMATION_METHOD} run's contact samples",
              f"- `video_<method>.mp4`: tracking camera, {video.width}x{video.height} at "
              f"{video.fps:g} fps of simulated time (normal speed); a run that reached the goal "
              f"is shown until {VIDEO_TAIL_S:g} s after it got there",
              "- `<method>/summary.json`, `<method>/log.npz`: each run as `safewalk run` writes "
              "it (the log's `footstep_*` arrays: touchdown time, step length and landed foot "
              "position of every step); `<method>/snapshots.png`: that run's snapshots", ""]
    return "\n".join(lines)
