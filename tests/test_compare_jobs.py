"""The simulate and render jobs: videos at normal speed, each run's files."""

import json

import imageio_ffmpeg
import numpy as np
import pytest

from compare_case import FPS, HEIGHT, WIDTH


def test_videos_play_at_normal_speed(compared):
    _, out, _ = compared
    record = json.loads((out / "comparison.json").read_text())
    for row in record["methods"]:
        if not row["available"]:
            continue
        frames = imageio_ffmpeg.read_frames(str(out / row["video"]))
        meta = next(frames)
        images = [np.frombuffer(f, np.uint8).reshape(HEIGHT, WIDTH, 3) for f in frames]
        assert tuple(meta["size"]) == (WIDTH, HEIGHT)
        assert meta["fps"] == pytest.approx(FPS)
        # One frame per 1/FPS of simulated time: the video lasts as long as what it shows.
        assert abs(len(images) - FPS * row["video_end_s"]) <= 2
        assert images[-1].std() > 5


def test_each_run_keeps_its_files(compared):
    _, out, _ = compared
    for method in ("baseline", "cbf"):
        summary = json.loads((out / method / "summary.json").read_text())
        assert summary["method"] == method
        with np.load(out / method / "log.npz") as log:
            assert {"t", "pelvis", "yaw", "h", "boxes", "box_names"} <= set(log.files)
            assert log["footstep_xy"].shape == (len(log["footstep_t"]), 2)
            assert len(log["footstep_t"]) == summary["n_steps"] > 0
    estimation = json.loads((out / "estimation.json").read_text())
    assert set(estimation["boxes"]) == {"heavy", "light"}
