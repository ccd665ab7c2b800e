import json

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest

from safewalk.analysis import render
from safewalk.cli import main
from safewalk.runner import run_episode
from safewalk.scenario import load_scenario

# A ball over a plane: rendering is what is tested, so the smallest scene that shows something.
BALL = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3"/>
    <geom type="plane" size="3 3 0.1" rgba="0.3 0.5 0.7 1"/>
    <body name="ball" pos="0 0 1"><freejoint/><geom size="0.2" rgba="1 0.5 0 1"/></body>
  </worldbody>
</mujoco>
"""
WIDTH, HEIGHT = 160, 120


@pytest.fixture(scope="module")
def ball():
    model = mujoco.MjModel.from_xml_string(BALL)
    try:
        render.VideoRecorder(model, width=WIDTH, height=HEIGHT, track_body="ball").close()
    except render.RenderError as err:
        pytest.skip(f"offscreen rendering unavailable: {err}")
    return model


def read_mp4(path):
    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    return meta, [np.frombuffer(f, np.uint8) for f in frames]


def test_recorder_captures_at_the_video_rate_and_writes_a_parseable_mp4(ball, tmp_path):
    data = mujoco.MjData(ball)
    # 100 steps of 2 ms at 25 fps: a frame every 20 steps, the first at the first call.
    with render.VideoRecorder(ball, fps=25, width=WIDTH, height=HEIGHT,
                              track_body="ball") as recorder:
        captured = []
        for _ in range(100):
            mujoco.mj_step(ball, data)
            captured.append(recorder.maybe_capture(data))
        assert recorder.n_frames == 5
        assert [i for i, c in enumerate(captured) if c] == [0, 20, 40, 60, 80]
        assert recorder.duration_s == pytest.approx(0.2)
        path = recorder.write(tmp_path / "v.mp4")
        with pytest.raises(RuntimeError, match="already written"):
            recorder.write(tmp_path / "again.mp4")
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]  # no temporary left beside it
    meta, frames = read_mp4(path)
    assert meta["codec"] == "h264"
    assert meta["size"] == (WIDTH, HEIGHT)
    assert meta["fps"] == pytest.approx(25)
    assert len(frames) == 5
    assert all(f.size == WIDTH * HEIGHT * 3 for f in frames)


def test_write_without_frames_is_an_error(ball, tmp_path):
    with render.VideoRecorder(ball, width=WIDTH, height=HEIGHT, track_body="ball") as recorder:
        with pytest.raises(RuntimeError, match="no frame"):
            recorder.write(tmp_path / "v.mp4")
    assert not list(tmp_path.iterdir())


def test_snapshots_have_the_frame_shape(ball):
    data = mujoco.MjData(ball)
    mujoco.mj_forward(ball, data)
    custom = mujoco.MjvCamera()
    custom.lookat[:] = [0.0, 0.0, 1.0]
    custom.distance = 2.0
    with render.VideoRecorder(ball, width=WIDTH, height=HEIGHT, track_body="ball",
                              course_center=(0.0, 0.0), course_span=2.0) as recorder:
        images = [recorder.snapshot(data, camera) for camera in ("track", "side", "top", custom)]
        with pytest.raises(ValueError, match="unknown camera"):
            recorder.snapshot(data, "front")
    for image in images:
        assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == np.uint8
        assert image.std() > 5  # something was drawn, not a blank buffer
    assert not np.array_equal(images[1], images[2])


def test_video_frames_skip_anti_aliasing_and_snapshots_keep_it(ball):
    # No shadow and no reflection in this scene: multisampling is all that differs.
    model = mujoco.MjModel.from_xml_string(BALL.replace('<light pos="0 0 3"/>',
                                                        '<light pos="0 0 3" castshadow="false"/>'))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    frames = {}
    for full_quality in (False, True):
        with render.VideoRecorder(model, width=WIDTH, height=HEIGHT, track_body="ball",
                                  full_quality=full_quality) as recorder:
            recorder.maybe_capture(data)
            frames[full_quality] = (recorder._frame.copy(), recorder.snapshot(data, "track"))
    assert model.vis.quality.offsamples == 4  # the model is left as it was
    video, snapshot = frames[False]
    # Anti-aliased edges blend the ball into the floor: colours a plain edge does not have.
    assert len(np.unique(snapshot.reshape(-1, 3), axis=0)) > len(
        np.unique(video.reshape(-1, 3), axis=0))
    full_video, full_snapshot = frames[True]
    assert np.array_equal(full_video, full_snapshot)
    assert np.array_equal(full_snapshot, snapshot)


def test_bad_recorder_arguments(ball):
    with pytest.raises(ValueError, match="even"):
        render.VideoRecorder(ball, width=161, height=120, track_body="ball")
    with pytest.raises(ValueError, match="fps"):
        render.VideoRecorder(ball, fps=0.0, track_body="ball")


def test_missing_gl_backend_says_how_to_fix_it(monkeypatch):
    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(render.mujoco, "Renderer", no_gl)
    model = mujoco.MjModel.from_xml_string(BALL)
    with pytest.raises(render.RenderError, match="MUJOCO_GL=egl") as err:
        render.VideoRecorder(model, track_body="ball")
    assert "libosmesa6" in str(err.value) and "OpenGL platform" in str(err.value)


def test_snapshot_strip_row_and_overlay():
    frames = []
    for i in range(4):  # a white square moving right on black, as from a fixed camera
        frame = np.zeros((20, 40, 3), np.uint8)
        frame[5:10, 5 + 8 * i:10 + 8 * i] = 255
        frames.append(frame)
    row = render.snapshot_strip(frames, gap=3)
    assert row.shape == (20, 4 * 40 + 3 * 3, 3)
    assert np.array_equal(row[:, 43:83], frames[1]) and (row[:, 40:43] == 255).all()
    overlay = render.snapshot_strip(frames, "overlay", faintest=0.25)
    assert overlay.shape == frames[0].shape
    assert (overlay[7, 5 + 8 * 3] == 255).all()  # the last frame opaque
    assert 0 < overlay[7, 5, 0] < 255  # the first one faint over the background
    assert (overlay[15] == 0).all()  # the background untouched
    with pytest.raises(ValueError, match="one shape"):
        render.snapshot_strip([frames[0], frames[0][:10]])
    with pytest.raises(ValueError, match="layout"):
        render.snapshot_strip(frames, "grid")


class FakeViewer:
    def __init__(self, running=True):
        self.running = running
        self.syncs = 0

    def is_running(self):
        return self.running

    def sync(self):
        self.syncs += 1


class FakeData:
    time = 0.0


def test_real_time_sync_refreshes_at_its_rate_and_stops_when_closed():
    viewer, data = FakeViewer(), FakeData()
    sync = render.RealTimeSync(viewer, sync_hz=50.0)
    for tick in range(100):  # 0.1 s of a 1 kHz simulation
        data.time = tick * 0.001
        sync(data)
    assert viewer.syncs == 5
    viewer.running = False
    data.time = 1.0
    with pytest.raises(render.ViewerClosed):
        sync(data)


def test_view_without_display_exits_2_pointing_to_video(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "paper"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("safewalk: error: view needs a display")
    assert "safewalk run paper --video --out DIR" in err and "xvfb-run" in err


def test_video_needs_an_output_directory():
    with pytest.raises(ValueError, match="out_dir"):
        run_episode(load_scenario("flat"), video=render.VideoRecorder)


def test_run_video_writes_the_episode_mp4(ball, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "flat", "--set", "duration_s=1.0", "--video", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "results:" in printed and "rendered video in " in printed
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "summary.json", "video.mp4"]
    meta, frames = read_mp4(out / "video.mp4")
    assert meta["size"] == render.DEFAULT_SIZE
    assert meta["fps"] == pytest.approx(render.DEFAULT_FPS)
    summary = json.loads((out / "summary.json").read_text())
    assert len(frames) == round(summary["sim_time_s"] * render.DEFAULT_FPS)
    # ~30 frames at tens of ms each: the rendering is timed, and not in the simulation's time.
    assert summary["render_time_s"] > 0
    assert summary["real_time_factor"] == pytest.approx(
        summary["sim_time_s"] / summary["wall_time_s"])
