"""Running one episode into a result directory, and the result-set writer.

A run's files form one result: ``summary.json`` marks it complete. Each file is written
atomically (``safewalk.io``); across files, temporary files a killed earlier writer left are
removed, an older ``summary.json`` is removed first and the new one written last, so a directory
holding a ``summary.json`` always has the log (and video, and extra arrays) of that same run,
whenever the process dies.
"""

from __future__ import annotations

import contextlib
import pathlib
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import mujoco
import numpy as np

from safewalk.io import atomic_write_json, atomic_write_npz, remove_partial_files
from safewalk.runner.episode import Episode
from safewalk.scenario import Scenario


class FrameRecorder(Protocol):
    """Records frames of a running episode into a video (``safewalk.analysis.render``)."""

    def __enter__(self) -> FrameRecorder: ...

    def __exit__(self, *exc: object) -> None: ...

    def maybe_capture(self, data: mujoco.MjData) -> bool:
        """Capture a frame if one is due at ``data.time``."""

    def write(self, path: pathlib.Path) -> pathlib.Path:
        """Write the video (atomically)."""


RecorderFactory = Callable[[mujoco.MjModel], FrameRecorder]
"""Opens a frame recorder on a model, e.g. ``safewalk.analysis.render.VideoRecorder``."""


class _TimedCapture:
    """A recorder's ``maybe_capture`` as a step hook that adds up the time spent in it.

    Rendering a frame costs ~70 ms with a software renderer, far more than a physics step, so
    an episode's wall time with a video is mostly rendering; this is what is taken out of it.
    """

    def __init__(self, recorder: FrameRecorder) -> None:
        self._capture = recorder.maybe_capture
        self.seconds = 0.0

    def __call__(self, data: mujoco.MjData) -> None:
        start = time.perf_counter()
        self._capture(data)
        self.seconds += time.perf_counter() - start


def run_episode(scenario: Scenario, method: str = "baseline", seed: int = 0,
                out_dir: pathlib.Path | None = None, video: RecorderFactory | None = None,
                progress: bool = False) -> dict[str, Any]:
    """Run one episode and write ``summary.json`` and ``log.npz`` into ``out_dir``.

    With a video, ``wall_time_s`` and ``real_time_factor`` are the simulation's alone: the
    time spent rendering frames while the episode ran and writing the video is
    ``render_time_s``.

    Args:
        scenario: Validated scenario.
        method: ``baseline``, ``cbf`` or ``cbf-dob``.
        seed: Random seed.
        out_dir: Output folder (created); nothing is written when None.
        video: Opens a recorder whose frames go to ``out_dir/video.mp4``, or None; it is
            opened before the run, so a missing OpenGL backend fails before minutes of work.
        progress: Show a progress bar.

    Returns:
        The summary dict (also written as ``summary.json``).

    Raises:
        ValueError: ``video`` without ``out_dir``.
    """
    if video is not None and out_dir is None:
        raise ValueError("video needs out_dir: the video is written to out_dir/video.mp4")
    episode = Episode(scenario, method, seed)
    with contextlib.ExitStack() as resources:
        recorder = None
        capture = None
        if video is not None:
            recorder = resources.enter_context(video(episode.model))
            capture = _TimedCapture(recorder)
            episode.on_step = capture
        summary = episode.run(progress=progress)
        if capture is not None:
            _exclude_rendering(summary, capture.seconds)
        if out_dir is not None:
            write_result(pathlib.Path(out_dir), summary, episode, recorder)
    return summary


def _exclude_rendering(summary: dict[str, Any], render_s: float) -> None:
    """Take ``render_s`` of frame rendering out of a summary's wall time and real-time factor.

    The episode's clock ran through the step hook, so its wall time holds the rendering; the
    real-time factor a user compares between runs is the simulation's, with or without video.
    """
    wall = max(float(summary["wall_time_s"]) - render_s, 0.0)
    summary["wall_time_s"] = wall
    summary["real_time_factor"] = summary["sim_time_s"] / wall if wall > 0 else None
    summary["render_time_s"] = render_s


def episode_arrays(episode: Episode) -> dict[str, np.ndarray]:
    """The time-series log of an episode and its footsteps, as ``log.npz`` holds them.

    The footsteps (one row per touchdown): ``footstep_t`` [s], ``footstep_length_x`` (the
    sagittal step, heading frame [m]) and ``footstep_xy`` (the landed pivot, world [m]).
    """
    arrays = {k: np.asarray(v) for k, v in episode.log.items()}
    arrays["box_names"] = np.asarray(episode.scene.box_names, dtype=str)
    steps = np.array(episode.metrics.footsteps, dtype=float).reshape(-1, 4)
    arrays["footstep_t"] = steps[:, 0]
    arrays["footstep_length_x"] = steps[:, 1]
    arrays["footstep_xy"] = steps[:, 2:4]
    return arrays


def write_result(out_dir: pathlib.Path, summary: dict[str, Any], episode: Episode,
                 recorder: FrameRecorder | None = None,
                 arrays: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> None:
    """Write an episode's result into ``out_dir`` as one set: ``summary.json`` marks it complete.

    Args:
        out_dir: Output folder (created).
        summary: The episode's summary.
        episode: The finished episode (its log).
        recorder: A recorder whose frames go to ``video.mp4``, or None; the time writing it
            takes is added to ``summary["render_time_s"]`` (the dict is updated).
        arrays: Further ``.npz`` files of the run, file name → arrays by name.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_partial_files(out_dir)
    (out_dir / "summary.json").unlink(missing_ok=True)
    atomic_write_npz(out_dir / "log.npz", **episode_arrays(episode))
    for name, content in (arrays or {}).items():
        atomic_write_npz(out_dir / name, **content)
    if recorder is not None:
        start = time.perf_counter()
        recorder.write(out_dir / "video.mp4")
        # Finishing the encoding is rendering time too; it is added before the summary is
        # written, so summary.json and the returned dict agree.
        summary["render_time_s"] = (summary.get("render_time_s", 0.0)
                                    + time.perf_counter() - start)
    atomic_write_json(out_dir / "summary.json", summary)
