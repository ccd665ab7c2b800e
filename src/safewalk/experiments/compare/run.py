"""Running a comparison: every method on one scenario, on a pool of workers, and its outputs.

:func:`compare` simulates each method and renders its run (:mod:`~.jobs`), keeping the workers
busy, then writes the table and JSON (:mod:`~.tables`), Figure 4 (:mod:`~.fig4`), Figure 5 and
each run's snapshots. When the robot reached the goal, the video stops :data:`VIDEO_TAIL_S`
after it got there (the run itself continues to the scenario's duration, so a later fall would
make it a ``fell`` run, whose video is then shown in full).
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Mapping
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from safewalk.experiments.compare.fig4 import load_log, plot_fig4, probing_span
from safewalk.experiments.compare.jobs import (
    ESTIMATION_METHOD,
    VIDEO_TAIL_S,
    VideoOptions,
    init_worker,
    n_shown,
    render,
    simulate,
)
from safewalk.experiments.compare.tables import (
    PAPER_MASS_NOTE,
    MethodResult,
    format_table,
    is_paper,
    json_row,
    markdown,
)
from safewalk.experiments.pool import CONTEXT, WorkerPool
from safewalk.io import atomic_write_bytes, atomic_write_json, atomic_write_text
from safewalk.methods import METHOD_NAMES
from safewalk.scenario import Scenario

__all__ = ["DEFAULT_WORKERS", "Comparison", "compare"]

DEFAULT_WORKERS = 2
N_SNAPSHOTS = 6  # frames of each Fig. 4a/b strip (see _snapshot_events)
CLOSE_H = 0.3  # barrier value below which the robot counts as at a box, for snapshots [m²]


@dataclass
class Comparison:
    """What :func:`compare` produced.

    Attributes:
        scenario: The scenario compared.
        out_dir: Where everything was written.
        results: One entry per method, in :data:`METHOD_NAMES` order.
        table: The plain-text table (what the command prints).
        wall_time_s: Wall-clock time of the whole comparison [s].
        files: The files written, relative to ``out_dir``.
    """

    scenario: Scenario
    out_dir: Path
    results: list[MethodResult]
    table: str
    wall_time_s: float
    files: list[str]


def _video_end(summary: Mapping[str, Any]) -> float:
    """Where the video stops: shortly after the goal for a run that reached it, else its end."""
    end = float(summary["sim_time_s"])
    reached = summary.get("time_to_goal_s")
    if summary.get("status") == "reached" and reached is not None:
        return min(end, float(reached) + VIDEO_TAIL_S)
    return end


def _remove_stale(out_dir: Path, method: str) -> None:
    """Delete the files an earlier comparison wrote for a method that is not available now."""
    for path in (out_dir / f"video_{method}.mp4",
                 *(out_dir / method / name for name in ("summary.json", "log.npz",
                                                        "snapshots.png"))):
        path.unlink(missing_ok=True)


def compare(scenario: Scenario, out_dir: Path, *, seed: int = 0,
            workers: int = DEFAULT_WORKERS, video: VideoOptions | None = None,
            progress: bool = True) -> Comparison:
    """Run every method on ``scenario`` and write the comparison into ``out_dir``.

    Args:
        scenario: Validated scenario.
        out_dir: Output folder (created).
        seed: Random seed of every episode (perception noise), the same for all methods.
        workers: Worker processes (simulations and renders run in them).
        video: Video rate and size; :class:`VideoOptions` defaults when None.
        progress: Show progress bars (only on a terminal).

    Returns:
        The comparison (its ``table`` is what ``safewalk compare`` prints).

    Raises:
        safewalk.analysis.render.RenderError: No OpenGL backend can render here (checked before
            any simulation starts).
        ValueError: ``workers`` below 1, or a bad video size.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    video = video or VideoOptions()
    wall_start = time.perf_counter()
    _check_rendering(video)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = _run_all(scenario, out_dir, seed, workers, video, progress)
    files = _write_outputs(scenario, out_dir, seed, results, video, wall_start)
    wall = time.perf_counter() - wall_start
    return Comparison(scenario, out_dir, [results[m] for m in METHOD_NAMES],
                      format_table([results[m] for m in METHOD_NAMES], scenario, "text"),
                      wall, files)


def _check_rendering(video: VideoOptions) -> None:
    """Open (and close) a renderer, so a missing OpenGL backend fails before minutes of work."""
    from safewalk.analysis.render import VideoRecorder
    from safewalk.world.scene import build_scene

    model = build_scene().model
    VideoRecorder(model, fps=video.fps, width=video.width, height=video.height).close()


def _run_all(scenario: Scenario, out_dir: Path, seed: int, workers: int, video: VideoOptions,
             progress: bool) -> dict[str, MethodResult]:
    """Simulate every method and render each run, keeping ``workers`` processes busy."""
    from tqdm import tqdm

    queue = CONTEXT.SimpleQueue()
    results: dict[str, MethodResult] = {}
    duration = scenario.duration_s
    # disable=None: no bars when stderr is not a terminal (logs, CI, pipes).
    sim_bar = tqdm(total=round(len(METHOD_NAMES) * duration, 2), desc="simulate",
                   unit="sim s", disable=None if progress else True, leave=False,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
                   "[{elapsed}<{remaining}]")
    render_bar = tqdm(total=0, desc="render  ", unit="frame", disable=None if progress else True,
                      leave=False)
    bars = {"sim": sim_bar, "render": render_bar}
    try:
        with WorkerPool(min(workers, 2 * len(METHOD_NAMES)), initializer=init_worker,
                        initargs=(queue,)) as pool:
            pending: dict[futures.Future, tuple[str, str]] = {
                pool.submit(simulate, scenario, method, seed, out_dir / method, video.fps):
                    ("sim", method) for method in METHOD_NAMES}
            while pending:
                done, _ = futures.wait(pending, timeout=0.2, return_when=futures.FIRST_COMPLETED)
                _drain(queue, bars)
                for future in done:
                    kind, method = pending.pop(future)
                    if kind == "render":
                        results[method].snapshots, results[method].timing["render_s"] = (
                            future.result())
                        continue
                    out = future.result()
                    result = _method_result(out, out_dir)
                    results[method] = result
                    sim_bar.update(duration - (result.summary.get("sim_time_s", 0.0)
                                               if result.available else 0.0))
                    if not result.available:
                        _remove_stale(out_dir, method)
                        continue
                    if out["estimation"] is not None:
                        from safewalk.analysis.estimation import write_estimation

                        write_estimation(out["estimation"], out_dir)
                    times = out["times"]
                    render_bar.total += n_shown(times, result.video_end_s)
                    render_bar.refresh()
                    future = pool.submit(render, scenario, times, out["poses"],
                                         result.video_end_s, out["snapshot_at"],
                                         out_dir / f"video_{method}.mp4", video)
                    pending[future] = ("render", method)
            _drain(queue, bars)
    finally:
        sim_bar.close()
        render_bar.close()
    return results


def _drain(queue: Any, bars: Mapping[str, Any]) -> None:
    while not queue.empty():
        kind, amount = queue.get()
        bars[kind].update(amount)


def _method_result(out: dict[str, Any], out_dir: Path) -> MethodResult:
    """The parent's record of a finished simulation job; picks the snapshots to render.

    Adds ``snapshot_at`` (indices of the recorded poses to snapshot) to ``out``.
    """
    if not out["available"]:
        return MethodResult(out["method"], False, reason=out["reason"])
    summary = out["summary"]
    end = _video_end(summary)
    events = _snapshot_events(load_log(out_dir, out["method"]), summary, end)
    times = out["times"]
    shown = times[:n_shown(times, end)]
    picked: dict[int, str] = {}
    for t, label in events:
        picked.setdefault(int(np.argmin(np.abs(shown - t))), label)
    out["snapshot_at"] = sorted(picked)
    return MethodResult(out["method"], True, summary=summary, steps=out["steps"],
                        final_boxes=out["final_boxes"], video_end_s=end,
                        snapshot_times=[float(times[i]) for i in out["snapshot_at"]],
                        snapshot_labels=[picked[i] for i in out["snapshot_at"]],
                        timing={"simulate_s": out["wall_s"]})


def _snapshot_events(log: Mapping[str, np.ndarray], summary: Mapping[str, Any],
                     end: float) -> list[tuple[float, str]]:
    """Up to :data:`N_SNAPSHOTS` moments worth a snapshot, in time order, with what they show.

    The start and the end, and for each box the moment the robot came closest to it (smallest
    h, if below :data:`CLOSE_H`) while probing and while navigating; moments too close to an
    earlier one are dropped, and the largest gaps are filled with evenly placed frames.
    """
    t = log["t"]
    shown = t <= end
    span = probing_span(log, summary)
    probing = t <= span[1] if span is not None else np.zeros(len(t), dtype=bool)
    status = summary.get("status")
    final = {"reached": "at the goal", "fell": "fell"}.get(str(status), f"end ({status})")
    events: list[tuple[float, str, float]] = [(float(t[0]), "start", -math.inf),
                                              (end, final, -math.inf)]
    for mask, verb in ((probing & shown, "probing"), (~probing & shown, "closest to")):
        for i, name in enumerate(str(n) for n in log["box_names"]):
            if mask.any():
                k = np.flatnonzero(mask)[np.argmin(log["h"][mask, i])]
                if log["h"][k, i] < CLOSE_H:
                    events.append((float(t[k]), f"{verb} {name}", float(log["h"][k, i])))
    # The closest approaches first (start and end before all), then keep what is not crowded.
    min_gap = (end - float(t[0])) / (3 * N_SNAPSHOTS)
    kept: list[tuple[float, str]] = []
    for time_s, label, _ in sorted(events, key=lambda e: e[2]):
        if len(kept) < N_SNAPSHOTS and all(abs(time_s - k) >= min_gap for k, _ in kept):
            kept.append((time_s, label))
    kept.sort()
    while len(kept) < N_SNAPSHOTS and len(kept) > 1:
        gaps = np.diff([time_s for time_s, _ in kept])
        k = int(np.argmax(gaps))
        if gaps[k] < 2 * min_gap:
            break
        kept.insert(k + 1, (kept[k][0] + gaps[k] / 2, ""))
    return kept


def _write_outputs(scenario: Scenario, out_dir: Path, seed: int,
                   results: Mapping[str, MethodResult], video: VideoOptions,
                   wall_start: float) -> list[str]:
    rows = [results[m] for m in METHOD_NAMES]
    for row in rows:
        if row.available and row.snapshots:
            from safewalk.analysis.render import snapshot_strip

            _write_png(out_dir / row.method / "snapshots.png",
                       snapshot_strip(row.snapshots, "row"))
    plot_fig4(scenario, rows, out_dir / "fig4.png")
    record = {
        "scenario": scenario.name,
        "seed": seed,
        "paper_values_shown": is_paper(scenario),
        "video": {"fps": video.fps, "width": video.width, "height": video.height,
                  "tail_after_goal_s": VIDEO_TAIL_S},
        "wall_time_s": time.perf_counter() - wall_start,
        "methods": [json_row(row, scenario) for row in rows],
        "paper_notes": {"mass_estimates": PAPER_MASS_NOTE,
                        "yaw_error": "the paper does not say whether max or RMS"},
    }
    atomic_write_json(out_dir / "comparison.json", record)
    atomic_write_text(out_dir / "comparison.md", markdown(scenario, seed, rows, video))
    files = ["comparison.md", "comparison.json", "fig4.png"]
    if (out_dir / "fig5.png").exists() and results[ESTIMATION_METHOD].available:
        files += ["fig5.png", "estimation.json"]
    for row in rows:
        if row.available:
            files += [f"video_{row.method}.mp4",
                      *(f"{row.method}/{name}" for name in ("summary.json", "log.npz",
                                                           "snapshots.png"))]
    return files


def _write_png(path: Path, image: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    plt.imsave(buffer, image, format="png")
    atomic_write_bytes(path, buffer.getvalue())
