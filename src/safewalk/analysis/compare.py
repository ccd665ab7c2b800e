"""``safewalk compare``: every method on one scenario, side by side with the paper's results.

:func:`compare` runs the baseline, cbf and cbf-dob episodes of a scenario on a pool of worker
processes and writes, into its output folder::

    comparison.md       the metrics of every method beside the values the paper reports
    comparison.json     the same, one record per method (the paper's values under "paper")
    fig4.png            the paper's Figure 4: (a, b) snapshots of the baseline and of the
                        proposed method, (c) pelvis paths with the boxes and their safety
                        disks, (d) step lengths, (e) base yaw, (f) barrier values h
    fig5.png            the paper's Figure 5: box masses estimated from the cbf run's contacts
    estimation.json     the numbers behind fig5.png
    video_<method>.mp4  tracking-camera video of each run, at normal playback speed
    <method>/           the run itself: summary.json, log.npz, footsteps.npz, snapshots.png

Work is split so that two cores stay busy: each method's simulation is one job, which records
the robot and box poses at the video rate; rendering its video and snapshots from those poses is
a second job, submitted as soon as the simulation ends. Rendering does not change the
simulation (poses are replayed into a fresh ``MjData``), so the video shows exactly the run
that the figures and the table describe. When the robot reached the goal, the video stops
:data:`VIDEO_TAIL_S` after it got there (the run itself continues to the scenario's duration, so
a later fall would make it a ``fell`` run, whose video is then shown in full).

A method that is not implemented in this version (its episode raises ``NotImplementedError``)
is reported as "not available" in every output rather than failing the comparison.
"""

from __future__ import annotations

import io
import math
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent import futures
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from safewalk.io import atomic_write_bytes, atomic_write_json, atomic_write_text
from safewalk.methods import METHOD_NAMES
from safewalk.scenario import Scenario

__all__ = ["COMPARE_METHODS", "PAPER_RESULTS", "Comparison", "MethodResult", "VideoOptions",
           "compare", "format_table"]

COMPARE_METHODS = METHOD_NAMES
DEFAULT_WORKERS = 2
# The run whose contact samples give Fig. 5 (both safety methods probe alike; cbf always runs).
ESTIMATION_METHOD = "cbf"
# The proposed method of Fig. 4b, and the method shown when it is not available.
PROPOSED_METHOD, PROPOSED_FALLBACK = "cbf-dob", "cbf"
VIDEO_TAIL_S = 2.0  # the video continues this long after the goal is reached [s]
N_SNAPSHOTS = 6  # frames of each Fig. 4a/b strip (see _snapshot_events)
CLOSE_H = 0.3  # barrier value below which the robot counts as at a box, for snapshots [m²]
# The video's view (behind and to the right of the robot): the robot large, the boxes near it
# in view. The fixed side view of the whole course makes the robot too small in a strip.
SNAPSHOT_CAMERA: Literal["track"] = "track"
SNAPSHOT_GAP = 6  # white space between the frames of a strip [px]
FIG_WIDTH = 16.0  # Figure 4 width [in]
PROGRESS_SIM_S = 0.5  # a simulation job reports progress every this many simulated seconds
PROGRESS_FRAMES = 10  # a render job reports progress every this many frames
# The paper's colours in Fig. 4: baseline green, cbf blue, cbf-dob red.
COLOURS = {"baseline": "tab:green", "cbf": "tab:blue", "cbf-dob": "tab:red"}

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


@dataclass(frozen=True)
class VideoOptions:
    """How the videos are rendered.

    The defaults keep the comparison of the paper scenario near two minutes on two cores with
    Mesa's software renderer, where the videos are most of the work: a frame of the Cassie
    meshes (~94 000 triangles) costs ~70 ms at 480×360 and ~90 ms at 640×480 (the vertex work
    does not shrink with the image), so the frame rate is what sets the cost; 20 fps still shows
    each ~0.35 s step in seven frames.

    Attributes:
        fps: Frames per second of simulated time, which is also the playback rate, so the
            videos play at normal speed.
        width: Frame width [px], even.
        height: Frame height [px], even.
    """

    fps: float = 20.0
    width: int = 480
    height: int = 360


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


@dataclass
class Comparison:
    """What :func:`compare` produced.

    Attributes:
        scenario: The scenario compared.
        out_dir: Where everything was written.
        results: One entry per method, in :data:`COMPARE_METHODS` order.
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


# --------------------------------------------------------------------------------------------
# Worker processes
# --------------------------------------------------------------------------------------------

_progress: Any = None  # the parent's progress queue, inside a worker process


def _init_worker(progress: Any) -> None:
    global _progress
    _progress = progress


def _report(kind: str, amount: float) -> None:
    if _progress is not None:
        _progress.put((kind, amount))


class _RunTracker:
    """Step hook of a simulation job: poses at the video rate, footsteps, progress.

    Args:
        episode: The episode (its controller's gait state is read after every step).
        fps: Rate of the recorded poses [1/s of simulated time].
    """

    def __init__(self, episode: Any, fps: float) -> None:
        self._episode = episode
        self._period = 1.0 / fps
        self._slack = 0.5 * episode.model.opt.timestep
        self._next_pose = 0.0
        self._next_report = PROGRESS_SIM_S
        self._step_count = 0
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.steps: list[tuple[float, float, float, float]] = []

    def __call__(self, data: Any) -> None:
        controller = self._episode.controller
        gait = controller.gait
        if gait.step_count != self._step_count:
            # The stance switched this tick: the new stance foot is the one that just landed.
            self._step_count = gait.step_count
            foot = controller.kin.ankle_pos[gait.stance]
            self.steps.append((float(data.time), float(gait.last_step[0]), float(foot[0]),
                               float(foot[1])))
        if data.time >= self._next_pose - self._slack:
            self.times.append(float(data.time))
            self.poses.append(data.qpos.copy())
            self._next_pose += self._period
        if data.time >= self._next_report:
            _report("sim", PROGRESS_SIM_S)
            self._next_report += PROGRESS_SIM_S


def _simulate(scenario: Scenario, method: str, seed: int, run_dir: Path,
              fps: float) -> dict[str, Any]:
    """Simulation job: run one episode, write its files, return what the parent needs."""
    from safewalk.analysis.estimation import estimates_from_episode
    from safewalk.robot.kinematics import quat_yaw
    from safewalk.runner import Episode, write_result

    try:
        episode = Episode(scenario, method, seed)
    except NotImplementedError as err:
        return {"method": method, "available": False, "reason": str(err)}
    start = time.perf_counter()
    tracker = _RunTracker(episode, fps)
    episode.on_step = tracker
    summary = episode.run()
    steps = np.array(tracker.steps, dtype=float).reshape(-1, 4)
    write_result(run_dir, summary, episode, arrays={"footsteps.npz": {
        "t": steps[:, 0], "step_length_x": steps[:, 1], "foot_xy": steps[:, 2:4]}})
    data = episode.data
    final_boxes = np.array([[*data.xpos[b][:2], quat_yaw(data.xquat[b])]
                            for b in episode.scene.box_bodies]).reshape(-1, 3)
    return {"method": method, "available": True, "summary": summary, "steps": steps,
            "final_boxes": final_boxes, "times": np.array(tracker.times),
            "poses": np.array(tracker.poses),
            "estimation": (estimates_from_episode(episode, summary)
                           if method == ESTIMATION_METHOD else None),
            "wall_s": time.perf_counter() - start}


def _render(scenario: Scenario, times: np.ndarray, poses: np.ndarray, end_s: float,
            snapshot_at: Sequence[int], video_path: Path,
            video: VideoOptions) -> tuple[list[np.ndarray], float]:
    """Render job: replay recorded poses into a video, and snapshots at the given pose indices.

    Returns:
        The snapshots and the job's wall-clock time [s].
    """
    start = time.perf_counter()
    import mujoco

    from safewalk.analysis.render import VideoRecorder
    from safewalk.world.scene import BoxSpec, build_scene

    boxes = [BoxSpec(o.name, o.position, o.yaw, o.size, o.mass_kg, o.friction)
             for o in scenario.obstacles]
    model = build_scene(boxes).model
    data = mujoco.MjData(model)
    shown = _n_shown(times, end_s)
    snap_at = set(snapshot_at)
    snapshots = []
    with VideoRecorder(model, fps=video.fps, width=video.width, height=video.height) as recorder:
        for i in range(shown):
            data.time = times[i]
            data.qpos[:] = poses[i]
            mujoco.mj_kinematics(model, data)
            recorder.maybe_capture(data)
            if i in snap_at:
                # At the video's size, with the shadows and reflections video frames skip.
                snapshots.append(recorder.snapshot(data, SNAPSHOT_CAMERA))
            if (i + 1) % PROGRESS_FRAMES == 0:
                _report("render", PROGRESS_FRAMES)
        recorder.write(video_path)
    _report("render", shown % PROGRESS_FRAMES)
    return snapshots, time.perf_counter() - start


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def _n_shown(times: np.ndarray, end_s: float) -> int:
    """Number of recorded poses the video shows: those up to ``end_s``, at least the first."""
    return max(1, int(np.searchsorted(times, end_s, side="right")))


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
                                                        "footsteps.npz", "snapshots.png"))):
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
    return Comparison(scenario, out_dir, [results[m] for m in COMPARE_METHODS],
                      format_table([results[m] for m in COMPARE_METHODS], scenario, "text"),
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

    context = multiprocessing.get_context("spawn")
    queue = context.SimpleQueue()
    results: dict[str, MethodResult] = {}
    duration = scenario.duration_s
    # disable=None: no bars when stderr is not a terminal (logs, CI, pipes).
    sim_bar = tqdm(total=round(len(COMPARE_METHODS) * duration, 2), desc="simulate",
                   unit="sim s", disable=None if progress else True, leave=False,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
                   "[{elapsed}<{remaining}]")
    render_bar = tqdm(total=0, desc="render  ", unit="frame", disable=None if progress else True,
                      leave=False)
    bars = {"sim": sim_bar, "render": render_bar}
    pool = futures.ProcessPoolExecutor(min(workers, 2 * len(COMPARE_METHODS)),
                                       mp_context=context, initializer=_init_worker,
                                       initargs=(queue,))
    try:
        pending: dict[futures.Future, tuple[str, str]] = {
            pool.submit(_simulate, scenario, method, seed, out_dir / method, video.fps):
                ("sim", method) for method in COMPARE_METHODS}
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
                render_bar.total += _n_shown(times, result.video_end_s)
                render_bar.refresh()
                future = pool.submit(_render, scenario, times, out["poses"], result.video_end_s,
                                     out["snapshot_at"], out_dir / f"video_{method}.mp4",
                                     video)
                pending[future] = ("render", method)
        _drain(queue, bars)
    except BaseException:
        # A failed job or Ctrl-C: the other running job must not keep the command alive for
        # minutes. The executor has no public way to stop running jobs before Python 3.14.
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        sim_bar.close()
        render_bar.close()
    pool.shutdown()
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
    events = _snapshot_events(_load_log(out_dir, out["method"]), summary, end)
    times = out["times"]
    shown = times[:_n_shown(times, end)]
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
    span = _probing_span(log, summary)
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


# --------------------------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------------------------


def _write_outputs(scenario: Scenario, out_dir: Path, seed: int,
                   results: Mapping[str, MethodResult], video: VideoOptions,
                   wall_start: float) -> list[str]:
    rows = [results[m] for m in COMPARE_METHODS]
    for row in rows:
        if row.available and row.snapshots:
            from safewalk.analysis.render import snapshot_strip

            _write_png(out_dir / row.method / "snapshots.png",
                       snapshot_strip(row.snapshots, "row"))
    plot_fig4(scenario, rows, out_dir / "fig4.png")
    record = {
        "scenario": scenario.name,
        "seed": seed,
        "paper_values_shown": _is_paper(scenario),
        "video": {"fps": video.fps, "width": video.width, "height": video.height,
                  "tail_after_goal_s": VIDEO_TAIL_S},
        "wall_time_s": time.perf_counter() - wall_start,
        "methods": [_json_row(row, scenario) for row in rows],
        "paper_notes": {"mass_estimates": PAPER_MASS_NOTE,
                        "yaw_error": "the paper does not say whether max or RMS"},
    }
    atomic_write_json(out_dir / "comparison.json", record)
    atomic_write_text(out_dir / "comparison.md", _markdown(scenario, seed, rows, video))
    files = ["comparison.md", "comparison.json", "fig4.png"]
    if (out_dir / "fig5.png").exists() and results[ESTIMATION_METHOD].available:
        files += ["fig5.png", "estimation.json"]
    for row in rows:
        if row.available:
            files += [f"video_{row.method}.mp4",
                      *(f"{row.method}/{name}" for name in ("summary.json", "log.npz",
                                                           "footsteps.npz", "snapshots.png"))]
    return files


def _write_png(path: Path, image: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    plt.imsave(buffer, image, format="png")
    atomic_write_bytes(path, buffer.getvalue())


def _is_paper(scenario: Scenario) -> bool:
    return scenario.name == "paper"


def _ranked_boxes(scenario: Scenario) -> list[str]:
    """Box names by true mass, heaviest first: the paper's h1, h2, … order."""
    return [o.name for o in sorted(scenario.obstacles, key=lambda o: -o.mass_kg)]


JSON_FIELDS = ("status", "time_to_goal_s", "goal_error_m", "min_h", "min_h_probing",
               "max_step_length_x_m", "yaw_error_max_rad", "yaw_error_rms_rad",
               "mass_estimates_kg", "true_masses_kg", "priority", "obstacle_displacement_m",
               "saturation_fraction", "real_time_factor", "probe_done_time_s", "sim_time_s",
               "n_steps")


def _json_row(row: MethodResult, scenario: Scenario) -> dict[str, Any]:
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
    if _is_paper(scenario):
        out["paper"] = PAPER_RESULTS[row.method]
    return out


_Cell = Callable[[MethodResult], str]  # the text of one method's cell in a table row


def _num(value: Any, fmt: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "n/a"
    return format(value, fmt)


def _table_rows(scenario: Scenario) -> list[tuple[str, _Cell, Callable[[str], str] | None]]:
    """(label, our value, the paper's value) for every row of the comparison table."""
    paper = _is_paper(scenario)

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

    ranked = _ranked_boxes(scenario)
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


def _markdown(scenario: Scenario, seed: int, rows: Sequence[MethodResult],
              video: VideoOptions) -> str:
    lines = [f"# Comparison on scenario `{scenario.name}` (seed {seed})", ""]
    if _is_paper(scenario):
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
              "it; `<method>/footsteps.npz`: touchdown time, step length and landing foot "
              "position of every step; `<method>/snapshots.png`: that run's snapshots", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Figure 4
# --------------------------------------------------------------------------------------------


def _load_log(out_dir: Path, method: str) -> dict[str, np.ndarray]:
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
    logs = {r.method: _load_log(path.parent, r.method) for r in runs}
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
    step_h = (4.2 - 2 * 0.12) / len(COMPARE_METHODS)
    step_axes = [axes(11.2, tops["c"] + k * (step_h + 0.12), width - 11.2 - right, step_h)
                 for k in range(len(COMPARE_METHODS))]
    for ax in step_axes[1:]:
        ax.sharex(step_axes[0])
        ax.sharey(step_axes[0])
    _step_panel(step_axes, results, logs, scenario)
    panel_w = (width - left - right - 3 * 0.75) / 4
    _yaw_panel(axes(left, tops["e"], panel_w, 3.2), runs, logs, scenario)
    h_axes = [axes(left + (k + 1) * (panel_w + 0.75), tops["e"], panel_w, 3.2)
              for k in range(len(COMPARE_METHODS))]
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
    for r in runs:
        colour = COLOURS[r.method]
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


def _probing_span(log: Mapping[str, np.ndarray], summary: Mapping[str, Any]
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
        span = _probing_span(logs[r.method], r.summary)
        if span is not None:
            ax.axvspan(*span, color="0.88", label="probing")
        colour = COLOURS[r.method]
        if len(r.steps):
            ax.plot(r.steps[:, 0], r.steps[:, 1], "o-", color=colour, ms=2.5, lw=0.6)
            best = int(np.argmax(np.abs(r.steps[:, 1])))
            ax.plot(r.steps[best, 0], r.steps[best, 1], "*", color=colour, mec="k", ms=12,
                    label=f"max {abs(r.steps[best, 1]):.3f} m")
        if _is_paper(scenario) and "max_step_length_x_m" in PAPER_RESULTS[r.method]:
            value = PAPER_RESULTS[r.method]["max_step_length_x_m"]
            ax.axhline(value, color=colour, ls="--", lw=1.2, label=f"paper's max {value} m")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper right", ncol=3, framealpha=0.85)
    lengths = [abs(v) for r in results if r.available for v in r.steps[:, 1]]
    paper = [float(v["max_step_length_x_m"]) for v in PAPER_RESULTS.values()
             if _is_paper(scenario) and "max_step_length_x_m" in v]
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
    ranked = _ranked_boxes(scenario)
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
        span = _probing_span(log, r.summary)
        if span is not None:
            ax.axvspan(*span, color="0.88", label="probing (touches boxes)")
        for rank, name in enumerate(ranked):
            column = names.index(name)
            label = f"h{rank + 1} ({name})"
            ax.plot(log["t"], log["h"][:, column], color=COLOURS[r.method], ls=styles[rank % 4],
                    lw=1.3, label=label)
        ax.axhline(0.0, color="k", lw=1.0, label="h = 0")
        ax.legend(fontsize=8, loc="upper right")
