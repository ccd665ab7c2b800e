"""Offscreen rendering: episode videos, figure snapshots and the interactive viewer.

:class:`VideoRecorder` renders MuJoCo frames at a fixed video rate of *simulated* time, so the mp4
plays at normal speed whatever the simulation's wall-clock speed. Frames are streamed to an
H.264 encoder while the episode runs (25 s at 30 fps would be ~700 MB as raw frames) and the
finished file is moved into place atomically by :meth:`VideoRecorder.write`.

Cameras (all MuJoCo free cameras, so no camera has to be added to the model):

* ``track``: follows the pelvis at a fixed world direction, from behind and to the right of a
  robot walking along +x (the paper's course), so the boxes ahead and beside it are in view; its
  aim is low-pass filtered in videos so the lateral sway of each step does not shake the
  picture.
* ``side`` and ``top``: fixed views framing the whole course, for the snapshot strips of the
  paper's Figure 4a/b (see :func:`snapshot_strip`).

Video frames skip shadows, the floor's reflection and anti-aliasing by default, ten times
cheaper with a software renderer (Mesa); snapshots for figures draw all three.

Offscreen rendering needs an OpenGL backend chosen before MuJoCo is imported: on a machine
without a display set ``MUJOCO_GL=egl`` (or ``MUJOCO_GL=osmesa`` with libosmesa6 installed).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import mujoco
import numpy as np

from safewalk.io import atomic_write_bytes

if TYPE_CHECKING:
    from types import TracebackType

    from safewalk.runner import Episode

__all__ = ["DEFAULT_FPS", "DEFAULT_SIZE", "RealTimeSync", "RenderError", "VideoRecorder",
           "ViewerClosed", "fixed_camera", "snapshot_strip", "view_episode"]

CameraName = Literal["track", "side", "top"]

DEFAULT_FPS = 30.0
DEFAULT_SIZE = (640, 480)  # width, height [px]
# The paper's course: start at the origin, goal at [3.2, 0]; the fixed views frame it with margin.
DEFAULT_COURSE_CENTER = (1.6, 0.0)  # [m]
DEFAULT_COURSE_SPAN = 4.8  # ground length across the image [m]

TRACK_DISTANCE = 3.5  # [m]
TRACK_AZIMUTH = 55.0  # [deg]; 0 looks along +x: from behind-right, boxes beside the robot
TRACK_ELEVATION = -20.0  # [deg]; negative looks down
# The aim's height is fixed (not the pelvis's) so the up and down of the gait does not bob the view.
TRACK_HEIGHT = 0.6  # [m]
# Time constant of the aim's low-pass filter: longer than a step (~0.35 s), so the side-to-side
# sway is damped, short enough that the robot stays centred while walking.
TRACK_SMOOTHING_S = 0.5
SIDE_ELEVATION = -20.0  # [deg]; from above enough that the far box shows behind the near one
FIXED_HEIGHT = 0.45  # aim height of the fixed views [m]

VIEWER_SYNC_HZ = 60.0


class RenderError(RuntimeError):
    """Offscreen rendering is impossible in this process (no usable OpenGL backend)."""


class ViewerClosed(Exception):
    """The interactive viewer window was closed; raised from the step hook to end the episode."""


def floating_base(model: mujoco.MjModel) -> int:
    """The robot's floating base: the first body with a free joint (the robot precedes boxes)."""
    for body in range(1, model.nbody):
        joint = model.body_jntadr[body]
        if joint >= 0 and model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            return body
    raise ValueError("the model has no free body to track")


def _open_renderer(model: mujoco.MjModel, width: int, height: int,
                   multisamples: int | None = None) -> mujoco.Renderer:
    """A ``mujoco.Renderer``, or a :class:`RenderError` saying how to get an OpenGL backend.

    Args:
        model: Model to render.
        width: Frame width [px].
        height: Frame height [px].
        multisamples: Anti-aliasing samples per pixel of the offscreen buffer; None: the
            model's own (``vis.quality.offsamples``). The model is left as it was: the buffer
            reads the value only when the renderer's context is made.
    """
    samples = model.vis.quality.offsamples
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if multisamples is not None:
                model.vis.quality.offsamples = multisamples
            renderer = mujoco.Renderer(model, height, width)
        except ValueError:
            raise  # frame larger than the model's offscreen buffer: MuJoCo's message says so
        except Exception as err:  # FatalError, ImportError, OSError: the backend failed
            # GLFW reports the reason (e.g. no DISPLAY) as warnings before the failure.
            reasons = [str(w.message) for w in caught] + [str(err)]
            backend = os.environ.get("MUJOCO_GL") or "unset, i.e. GLFW, which needs a display"
            raise RenderError(
                f"cannot render offscreen (MUJOCO_GL={backend}): {reasons[0]}; set "
                "MUJOCO_GL=egl before starting Python, or MUJOCO_GL=osmesa with libosmesa6 "
                "installed") from err
        finally:
            model.vis.quality.offsamples = samples
    for w in caught:
        warnings.warn(w.message, w.category, stacklevel=3)
    return renderer


def _draw(renderer: mujoco.Renderer, data: mujoco.MjData, camera: mujoco.MjvCamera,
          full_quality: bool, out: np.ndarray) -> np.ndarray:
    """One frame of ``data`` seen by ``camera``, rendered into ``out``.

    Shadows and the floor's reflection only with ``full_quality``; anti-aliasing is the
    renderer's own (its buffer's multisampling).
    """
    renderer.update_scene(data, camera=camera)
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = (
        full_quality)
    return renderer.render(out=out)


def _free_camera(lookat: Sequence[float], distance: float, azimuth: float,
                 elevation: float) -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = lookat
    camera.distance = distance
    camera.azimuth = azimuth
    camera.elevation = elevation
    return camera


def fixed_camera(view: Literal["side", "top"], model: mujoco.MjModel, aspect: float,
                 center: Sequence[float] = DEFAULT_COURSE_CENTER,
                 span: float = DEFAULT_COURSE_SPAN) -> mujoco.MjvCamera:
    """A still camera showing ``span`` metres of ground around ``center`` across the image.

    Args:
        view: ``side`` (from −y, +x to the right, tilted down so both rows of boxes show) or
            ``top`` (straight down, +x to the right, +y up).
        model: Model whose vertical field of view the framing uses.
        aspect: Image width / height.
        center: Course centre x, y [m].
        span: Ground length to fit across the image width [m].

    Returns:
        The camera.
    """
    half_fovy = math.radians(model.vis.global_.fovy) / 2
    half_fovx = math.atan(math.tan(half_fovy) * aspect)
    distance = span / 2 / math.tan(half_fovx)
    lookat = (center[0], center[1], FIXED_HEIGHT)
    if view == "side":
        # Azimuth 90 looks along +y: the camera stands on the −y side with +x to the right.
        return _free_camera(lookat, distance, 90.0, SIDE_ELEVATION)
    if view == "top":
        return _free_camera(lookat, distance, 90.0, -90.0)
    raise ValueError(f"unknown fixed view {view!r}; expected 'side' or 'top'")


class VideoRecorder:
    """Renders frames of a simulation at a fixed video rate of simulated time.

    Call :meth:`maybe_capture` after every control tick (or step); it renders only when the next
    frame is due (a float comparison otherwise). :meth:`write` finishes the H.264 mp4 and moves
    it into place. Use it as a context manager (or call :meth:`close`) to release the OpenGL
    context, the encoder and its temporary file.

    Args:
        model: Model to render (its offscreen buffer must hold ``width`` × ``height``).
        fps: Video frames per second of simulated time.
        width: Frame width [px] (even, for the H.264 colour format).
        height: Frame height [px] (even).
        camera: Camera of the video: ``track``, ``side`` or ``top``.
        track_body: Body the ``track`` camera follows (name or id); None: the floating base.
        course_center: Centre x, y of the fixed views [m].
        course_span: Ground length across the fixed views [m].
        crf: H.264 constant rate factor (lower is better quality and larger files).
        full_quality: Draw shadows and the floor's reflection in video frames too, and
            anti-alias them with the model's multisampling. Off by default: with Mesa's
            software renderer on one core a 480×360 frame takes ~45 ms without them, ~90 ms
            with the model's 4× multisampling and ~450 ms with shadows and reflection too
            (shadows ~300 ms). Snapshots always draw all three, with a renderer of their own.

    Raises:
        RenderError: No OpenGL backend is usable here.
        ValueError: Bad rate, size or camera name.
    """

    def __init__(self, model: mujoco.MjModel, *, fps: float = DEFAULT_FPS,
                 width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1],
                 camera: CameraName = "track", track_body: str | int | None = None,
                 course_center: Sequence[float] = DEFAULT_COURSE_CENTER,
                 course_span: float = DEFAULT_COURSE_SPAN, crf: float = 23.0,
                 full_quality: bool = False) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps!r}")
        if width % 2 or height % 2:
            raise ValueError(f"frame size must be even for H.264, got {width}x{height}")
        if camera not in ("track", "side", "top"):
            raise ValueError(f"unknown camera {camera!r}; expected track, side or top")
        self.model = model
        self.fps = float(fps)
        self.width, self.height = width, height
        self.camera: CameraName = camera
        self.crf = crf
        self.full_quality = full_quality
        self.n_frames = 0
        self._body = (floating_base(model) if track_body is None
                      else model.body(track_body).id)
        views: tuple[Literal["side", "top"], ...] = ("side", "top")
        self._cameras = {view: fixed_camera(view, model, width / height, course_center,
                                            course_span) for view in views}
        self._track = _free_camera((0.0, 0.0, TRACK_HEIGHT), TRACK_DISTANCE, TRACK_AZIMUTH,
                                   TRACK_ELEVATION)
        self._smoothing = 1.0 - math.exp(-1.0 / (self.fps * TRACK_SMOOTHING_S))
        # Frame k is due at t0 + k / fps (t0: time of the first call); half a physics step of
        # slack takes the step nearest to that time rather than the one after it.
        self._t0: float | None = None
        self._slack = 0.5 * model.opt.timestep
        self._due = -math.inf  # simulated time from which the next frame is captured
        self._frame = np.empty((height, width, 3), dtype=np.uint8)
        self._tmpdir: tempfile.TemporaryDirectory[str] | None = None
        self._writer: Any = None  # mediapy.VideoWriter once the first frame is captured
        self._written = False
        self._renderer: mujoco.Renderer | None = _open_renderer(
            model, width, height, None if full_quality else 0)
        # Snapshots for figures are anti-aliased: their renderer is opened at the first one.
        self._snapshot_renderer: mujoco.Renderer | None = (
            self._renderer if full_quality else None)

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Release the renderer, the encoder and the temporary video (idempotent)."""
        if self._writer is not None:
            try:
                self._writer.close()
            finally:
                self._writer = None
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None
        snapshots = self._snapshot_renderer
        if snapshots is not None and snapshots is not self._renderer:
            snapshots.close()
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = self._snapshot_renderer = None

    @property
    def duration_s(self) -> float:
        """Playback length of the frames captured so far [s]."""
        return self.n_frames / self.fps

    def maybe_capture(self, data: mujoco.MjData) -> bool:
        """Capture a video frame if one is due at ``data.time``.

        Args:
            data: Simulation state, kinematics computed (after ``mj_step`` or ``mj_step1``).

        Returns:
            Whether a frame was captured.

        Raises:
            RuntimeError: The video was already written, or the recorder is closed.
        """
        if data.time < self._due:
            return False
        if self._written:
            raise RuntimeError("the video was already written; use a new VideoRecorder")
        target = data.xpos[self._body]
        if self._t0 is None:
            self._t0 = float(data.time)
            self._track.lookat[:2] = target[:2]
        else:
            self._track.lookat[:2] += self._smoothing * (target[:2] - self._track.lookat[:2])
        if self._renderer is None:
            raise RuntimeError("the recorder is closed")
        frame = _draw(self._renderer, data, self._track if self.camera == "track"
                      else self._cameras[self.camera], self.full_quality, self._frame)
        if self._writer is None:
            self._writer = self._open_writer()
        self._writer.add_image(frame)
        self.n_frames += 1
        self._due = self._t0 + self.n_frames / self.fps - self._slack
        return True

    def snapshot(self, data: mujoco.MjData,
                 camera: CameraName | mujoco.MjvCamera = "side") -> np.ndarray:
        """Render one frame (independent of the video's camera filter).

        Args:
            data: Simulation state, kinematics computed.
            camera: ``side`` or ``top`` (fixed views of the course), ``track`` (aimed at the
                tracked body's current position), or any ``mujoco.MjvCamera``.

        Returns:
            RGB image, shape (height, width, 3), dtype uint8 (a new array).
        """
        if isinstance(camera, mujoco.MjvCamera):
            cam = camera
        elif camera == "track":
            cam = _free_camera((*data.xpos[self._body][:2], TRACK_HEIGHT), TRACK_DISTANCE,
                               TRACK_AZIMUTH, TRACK_ELEVATION)
        elif camera in self._cameras:
            cam = self._cameras[camera]
        else:
            raise ValueError(f"unknown camera {camera!r}; expected track, side, top or an "
                             "MjvCamera")
        if self._snapshot_renderer is None:
            if self._renderer is None:
                raise RuntimeError("the recorder is closed")
            self._snapshot_renderer = _open_renderer(self.model, self.width, self.height)
        return _draw(self._snapshot_renderer, data, cam, True,
                     np.empty((self.height, self.width, 3), dtype=np.uint8))

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Finish the video and write it to ``path`` atomically; the recorder then stops.

        Args:
            path: Destination ``.mp4``; its directory must exist.

        Returns:
            The destination path.

        Raises:
            RuntimeError: No frame was captured, or the video was already written.
        """
        if self._written:
            raise RuntimeError("the video was already written")
        if self._writer is None or self._tmpdir is None:
            raise RuntimeError("no frame was captured; call maybe_capture after each tick")
        writer, self._writer = self._writer, None
        writer.close()
        self._written = True
        self._due = -math.inf  # so the next maybe_capture reports the misuse at once
        encoded = Path(self._tmpdir.name) / "video.mp4"
        # Through safewalk.io: temporary file beside the destination, fsync, os.replace.
        return atomic_write_bytes(path, encoded.read_bytes())

    def _open_writer(self) -> Any:
        import imageio_ffmpeg
        import mediapy

        # No system ffmpeg is assumed: imageio-ffmpeg ships a static binary.
        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
        self._tmpdir = tempfile.TemporaryDirectory(prefix="safewalk-video-")
        writer = mediapy.VideoWriter(Path(self._tmpdir.name) / "video.mp4",
                                     (self.height, self.width), fps=self.fps, crf=self.crf)
        return writer.__enter__()


def snapshot_strip(frames: Sequence[np.ndarray], layout: Literal["row", "overlay"] = "row", *,
                   gap: int = 6, threshold: int = 30, faintest: float = 0.35) -> np.ndarray:
    """Compose frames into one figure panel.

    Args:
        frames: RGB images of equal shape (H, W, 3), uint8, in time order.
        layout: ``row`` puts them side by side with white gaps; ``overlay`` superimposes the
            moving parts of frames taken from one fixed camera (``side`` or ``top``) on their
            common background, earlier frames fainter — the robot's path in one picture.
        gap: White space between frames in a row [px].
        threshold: Colour difference from the background (0–255, any channel) that marks a
            pixel as moving, for ``overlay``.
        faintest: Opacity of the first frame in an overlay; the last is opaque.

    Returns:
        The composed RGB image, uint8.
    """
    if not frames:
        raise ValueError("no frames to compose")
    shapes = {np.shape(f) for f in frames}
    if len(shapes) != 1 or len(next(iter(shapes))) != 3:
        raise ValueError(f"frames must be RGB images of one shape, got shapes {sorted(shapes)}")
    stack = np.stack([np.asarray(f, dtype=np.uint8) for f in frames])
    if layout == "row":
        n, height, width, _ = stack.shape
        out = np.full((height, n * width + (n - 1) * gap, 3), 255, dtype=np.uint8)
        for i, frame in enumerate(stack):
            out[:, i * (width + gap):i * (width + gap) + width] = frame
        return out
    if layout == "overlay":
        # The per-pixel median is the scene without the robot, provided the robot covers each
        # pixel in fewer than half of the frames (true for a walk across a fixed view).
        background = np.median(stack, axis=0)
        out = background.copy()
        n = len(stack)
        for i, frame in enumerate(stack):
            moving = np.abs(frame.astype(np.int16) - background).max(axis=2) > threshold
            alpha = 1.0 if n == 1 else faintest + (1.0 - faintest) * i / (n - 1)
            out[moving] = alpha * frame[moving] + (1.0 - alpha) * out[moving]
        return np.round(out).astype(np.uint8)
    raise ValueError(f"unknown layout {layout!r}; expected 'row' or 'overlay'")


class RealTimeSync:
    """Step hook that paces a simulation to the wall clock and refreshes a passive viewer.

    Args:
        viewer: A ``mujoco.viewer`` passive handle (``is_running()``, ``sync()``).
        sync_hz: Viewer refreshes per simulated second.
    """

    def __init__(self, viewer: Any, sync_hz: float = VIEWER_SYNC_HZ) -> None:
        self.viewer = viewer
        self.period = 1.0 / sync_hz
        self._next = -math.inf
        self._start: tuple[float, float] | None = None  # (wall clock, sim time) at first call

    def __call__(self, data: mujoco.MjData) -> None:
        """Refresh the viewer if due and sleep to keep to real time.

        Raises:
            ViewerClosed: The viewer window was closed.
        """
        if data.time < self._next:
            return
        self._next = data.time + self.period
        if not self.viewer.is_running():
            raise ViewerClosed
        self.viewer.sync()
        now = time.perf_counter()
        if self._start is None:
            self._start = (now, float(data.time))
        ahead = (data.time - self._start[1]) - (now - self._start[0])
        if ahead > 0:  # slower than real time: no sleep, the viewer just runs slow
            time.sleep(ahead)


def view_episode(episode: Episode) -> dict[str, Any] | None:
    """Run ``episode`` in MuJoCo's interactive viewer at real-time speed.

    The viewer follows the pelvis (a tracking camera; drag to change the view). The window
    closes when the episode ends: waiting for a person to close it would hang under xvfb-run.

    Args:
        episode: A fresh episode (not run yet).

    Returns:
        The episode summary, or None if the window was closed before the episode ended.
    """
    import mujoco.viewer

    with mujoco.viewer.launch_passive(episode.model, episode.data) as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        viewer.cam.trackbodyid = episode.scene.layout.pelvis_body
        viewer.cam.distance = TRACK_DISTANCE
        viewer.cam.azimuth = TRACK_AZIMUTH
        viewer.cam.elevation = TRACK_ELEVATION
        episode.on_step = RealTimeSync(viewer)
        try:
            summary = episode.run()
        except ViewerClosed:
            return None
        finally:
            episode.on_step = None
        return summary
