"""The worker-process jobs of ``safewalk compare``: simulate a method, render its video.

Work is split so that two cores stay busy: each method's simulation is one job, which records
the robot and box poses at the video rate; rendering its video and snapshots from those poses is
a second job, submitted as soon as the simulation ends. Rendering does not change the
simulation (poses are replayed into a fresh ``MjData``), so the video shows exactly the run
that the figures and the table describe. Jobs report their progress to the parent through the
queue given to :func:`init_worker`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from safewalk.scenario import Scenario

__all__ = ["ESTIMATION_METHOD", "VIDEO_TAIL_S", "VideoOptions", "init_worker", "n_shown", "render",
           "simulate"]

# The run whose contact samples give Fig. 5 (both safety methods probe alike; cbf always runs).
ESTIMATION_METHOD = "cbf"
VIDEO_TAIL_S = 2.0  # the video continues this long after the goal is reached [s]
# The video's view (behind and to the right of the robot): the robot large, the boxes near it
# in view. The fixed side view of the whole course makes the robot too small in a strip.
SNAPSHOT_CAMERA: Literal["track"] = "track"
PROGRESS_SIM_S = 0.5  # a simulation job reports progress every this many simulated seconds
PROGRESS_FRAMES = 10  # a render job reports progress every this many frames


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


_progress: Any = None  # the parent's progress queue, inside a worker process


def init_worker(progress: Any) -> None:
    """Pool initializer: jobs of this worker report progress to ``progress``, a queue."""
    global _progress
    _progress = progress


def _report(kind: str, amount: float) -> None:
    if _progress is not None:
        _progress.put((kind, amount))


class _RunTracker:
    """Step hook of a simulation job: poses at the video rate, progress.

    Args:
        episode: The episode.
        fps: Rate of the recorded poses [1/s of simulated time].
    """

    def __init__(self, episode: Any, fps: float) -> None:
        self._period = 1.0 / fps
        self._slack = 0.5 * episode.model.opt.timestep
        self._next_pose = 0.0
        self._next_report = PROGRESS_SIM_S
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []

    def __call__(self, data: Any) -> None:
        if data.time >= self._next_pose - self._slack:
            self.times.append(float(data.time))
            self.poses.append(data.qpos.copy())
            self._next_pose += self._period
        if data.time >= self._next_report:
            _report("sim", PROGRESS_SIM_S)
            self._next_report += PROGRESS_SIM_S


def simulate(scenario: Scenario, method: str, seed: int, run_dir: Path,
             fps: float) -> dict[str, Any]:
    """Simulation job: run one episode, write its files, return what the parent needs."""
    from safewalk.analysis.estimation import estimates_from_episode
    from safewalk.geometry import quat_yaw
    from safewalk.runner import Episode, write_result

    try:
        episode = Episode(scenario, method, seed)
    except NotImplementedError as err:
        return {"method": method, "available": False, "reason": str(err)}
    start = time.perf_counter()
    tracker = _RunTracker(episode, fps)
    episode.on_step = tracker
    summary = episode.run()
    # Per touchdown: time, step length along the heading, landed pivot x, y (the runner's).
    steps = np.array(episode.metrics.footsteps, dtype=float).reshape(-1, 4)
    write_result(run_dir, summary, episode)
    data = episode.data
    final_boxes = np.array([[*data.xpos[b][:2], quat_yaw(data.xquat[b])]
                            for b in episode.scene.box_bodies]).reshape(-1, 3)
    return {"method": method, "available": True, "summary": summary, "steps": steps,
            "final_boxes": final_boxes, "times": np.array(tracker.times),
            "poses": np.array(tracker.poses),
            "estimation": (estimates_from_episode(episode, summary)
                           if method == ESTIMATION_METHOD else None),
            "wall_s": time.perf_counter() - start}


def render(scenario: Scenario, times: np.ndarray, poses: np.ndarray, end_s: float,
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

    boxes = [BoxSpec.from_obstacle(o) for o in scenario.obstacles]
    model = build_scene(boxes, walls=scenario.walls).model
    data = mujoco.MjData(model)
    shown = n_shown(times, end_s)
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


def n_shown(times: np.ndarray, end_s: float) -> int:
    """Number of recorded poses the video shows: those up to ``end_s``, at least the first."""
    return max(1, int(np.searchsorted(times, end_s, side="right")))
