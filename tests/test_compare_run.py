"""``safewalk compare`` end to end on a shortened paper scenario, and its not-available path."""

import json
from dataclasses import replace

import matplotlib.image
import numpy as np
import pytest

from compare_case import FPS
from safewalk.cli import main
from safewalk.experiments import compare
from safewalk.experiments.compare.jobs import simulate
from safewalk.experiments.compare.run import _method_result
from safewalk.methods import METHOD_NAMES
from safewalk.scenario import load_scenario


def test_command_succeeds_and_prints_the_table(compared):
    code, out, printed = compared
    assert code == 0
    lines = printed.splitlines()
    assert lines[0].split() == ["metric", *METHOD_NAMES]
    assert lines[1].startswith("status")
    assert f"results in {out}: comparison.md" in printed


def test_a_method_that_is_not_built_is_reported_not_available(compared, monkeypatch):
    _, out, _ = compared
    scenario = load_scenario("paper", ["duration_s=1.5"])

    def not_built(*args, **kwargs):
        raise NotImplementedError("cbf-dob is not available yet")

    monkeypatch.setattr("safewalk.runner.Episode", not_built)
    result = _method_result(simulate(scenario, "cbf-dob", 0, out / "x", FPS),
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
