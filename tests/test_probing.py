"""A probing run in MuJoCo: the robot pokes both boxes and learns which is heavier."""

import json

import pytest

from safewalk.analysis.estimation import estimate_masses, write_estimation
from safewalk.cli import main
from safewalk.scenario import load_scenario


@pytest.fixture(scope="module")
def probed():
    # 20 s covers the walk to both standoffs, the two pokes, the settling steps and the walk
    # back to the start.
    return estimate_masses(load_scenario("paper", ["duration_s=20"]))


def test_probing_learns_the_order_without_falling(probed):
    summary = probed["summary"]
    assert summary["probe_done_time_s"] is not None
    assert not summary["fell"]
    assert probed["priority"] == ["heavy", "light"]
    heavy = summary["mass_estimates_kg"]["heavy"]
    light = summary["mass_estimates_kg"]["light"]
    assert heavy is not None and light is not None and heavy > 1.5 * light


def test_force_estimate_beats_the_paper_blend(probed):
    quality = probed["force_estimate"]
    assert quality["n_samples"] > 100
    assert quality["inverse_dynamics"]["mae_n"] < quality["paper_blend"]["mae_n"]


def test_estimation_outputs_are_written(probed, tmp_path):
    write_estimation(probed, tmp_path)
    data = json.loads((tmp_path / "estimation.json").read_text())
    assert set(data["boxes"]) == {"heavy", "light"}
    assert (tmp_path / "fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimate_command_rejects_a_scenario_without_boxes(capsys):
    assert main(["estimate", "flat"]) == 2
    assert "no obstacles" in capsys.readouterr().err
