"""``safewalk compare`` end to end on a shortened paper scenario, and its not-available path."""

import contextlib
import io
import json
from dataclasses import replace

import imageio_ffmpeg
import matplotlib.image
import numpy as np
import pytest

from safewalk.analysis import compare, render
from safewalk.cli import main
from safewalk.scenario import load_scenario
from safewalk.world.scene import build_scene

WIDTH, HEIGHT, FPS = 64, 48, 10
SETS = ["--set", "duration_s=1.5"]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    try:
        render.VideoRecorder(build_scene().model, width=WIDTH, height=HEIGHT).close()
    except render.RenderError as err:
        pytest.skip(f"offscreen rendering unavailable: {err}")
    out = tmp_path_factory.mktemp("compare")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["compare", "paper", "--out", str(out), *SETS, "--video-size",
                     f"{WIDTH}x{HEIGHT}", "--video-fps", str(FPS), "--quiet"])
    return code, out, printed.getvalue()


def test_command_succeeds_and_prints_the_table(compared):
    code, out, printed = compared
    assert code == 0
    lines = printed.splitlines()
    assert lines[0].split() == ["metric", *compare.COMPARE_METHODS]
    assert lines[1].startswith("status")
    assert f"results in {out}: comparison.md" in printed


def test_comparison_json_has_a_record_per_method_beside_the_paper(compared):
    _, out, _ = compared
    record = json.loads((out / "comparison.json").read_text())
    assert record["scenario"] == "paper" and record["paper_values_shown"]
    assert [row["method"] for row in record["methods"]] == list(compare.COMPARE_METHODS)
    for row in record["methods"]:
        assert row["paper"] == compare.PAPER_RESULTS[row["method"]]
        if not row["available"]:
            assert row["status"] == "not available" and row["reason"]
            continue
        for key in compare.JSON_FIELDS:
            assert key in row, key
        assert row["status"] in ("reached", "fell", "timeout", "diverged")
        assert set(row["min_h"]) == {"heavy", "light"}
        assert row["true_masses_kg"] == {"heavy": 15.0, "light": 5.0}
        assert set(row["obstacle_displacement_m"]) == {"heavy", "light"}
        assert 0.0 <= row["saturation_fraction"] <= 1.0
        assert row["real_time_factor"] > 0
    assert record["methods"][0]["available"]  # the baseline always runs


def test_comparison_md_holds_a_complete_table(compared):
    _, out, _ = compared
    text = (out / "comparison.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("|")]
    assert table[0] == "| metric | baseline | cbf | cbf-dob |"
    assert all(line.count("|") == 5 for line in table)
    labels = [line.split("|")[1].strip() for line in table[2:]]
    for label in ("status", "time to goal [s]", "min h heavy box (h1) [m^2]",
                  "max step length x [m]", "yaw error max [rad]", "yaw error RMS [rad]",
                  "light box moved [m]", "saturated ticks [%]", "real-time factor [x]"):
        assert label in labels
    assert "(paper: 0.124)" in text and "(paper: 0.295)" in text


def test_figures_are_images_with_content(compared):
    _, out, _ = compared
    for name in ("fig4.png", "fig5.png", "baseline/snapshots.png"):
        image = matplotlib.image.imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 40 and image.shape[1] > 40, name
        assert image[..., :3].std() > 0.05, name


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
        with np.load(out / method / "footsteps.npz") as steps:
            assert steps["foot_xy"].shape == (len(steps["t"]), 2)
    estimation = json.loads((out / "estimation.json").read_text())
    assert set(estimation["boxes"]) == {"heavy", "light"}


def test_a_method_that_is_not_built_is_reported_not_available(compared, monkeypatch):
    _, out, _ = compared
    scenario = load_scenario("paper", ["duration_s=1.5"])

    def not_built(*args, **kwargs):
        raise NotImplementedError("cbf-dob is not available yet")

    monkeypatch.setattr("safewalk.runner.Episode", not_built)
    result = compare._method_result(compare._simulate(scenario, "cbf-dob", 0, out / "x", FPS),
                                    out)
    assert not result.available and "not available" in result.reason
    with np.load(out / "baseline" / "log.npz") as log:
        final = np.column_stack((log["boxes"][-1].reshape(-1, 3)[:, :2], np.zeros(2)))
    baseline = compare.MethodResult("baseline", True, summary=json.loads(
        (out / "baseline" / "summary.json").read_text()), final_boxes=final)
    rows = [baseline, replace(baseline, method="cbf"), result]
    table = compare.format_table(rows, scenario, "text")
    assert "not available" in table.splitlines()[1]
    compare.plot_fig4(scenario, rows, out / "fig4_unavailable.png")
    assert matplotlib.image.imread(out / "fig4_unavailable.png").ndim == 3


@pytest.mark.parametrize("args", [["--video-size", "64"], ["--video-size", "63x48"],
                                  ["--video-size", "axb"], ["--video-size", "8x8"],
                                  ["--video-fps", "0"], ["--video-fps", "inf"],
                                  ["--workers", "0"]])
def test_bad_options_are_usage_errors(args, capsys):
    assert main(["compare", "paper", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("safewalk: error:") and err.count("\n") == 1
