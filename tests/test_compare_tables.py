"""The comparison's table and JSON beside the paper's values (of the shared compare run)."""

import dataclasses
import json

from safewalk.experiments import compare
from safewalk.methods import METHOD_NAMES
from safewalk.scenario import load_scenario


def test_comparison_json_has_a_record_per_method_beside_the_paper(compared):
    _, out, _ = compared
    record = json.loads((out / "comparison.json").read_text())
    assert record["scenario"] == "paper" and record["paper_values_shown"]
    assert [row["method"] for row in record["methods"]] == list(METHOD_NAMES)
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


def test_the_paper_values_stand_beside_ours_only_for_the_paper_scenario():
    paper = load_scenario("paper")
    other = dataclasses.replace(paper, name="other")
    rows = [compare.MethodResult(m, True, summary={"status": "reached",
                                                   "max_step_length_x_m": 0.2})
            for m in METHOD_NAMES]
    assert "(paper: 0.124)" in compare.format_table(rows, paper)
    assert "(paper:" not in compare.format_table(rows, other)
    table = compare.format_table(rows, other, "markdown").splitlines()
    assert table[0] == "| metric | baseline | cbf | cbf-dob |"
    labels = [line.split("|")[1].strip() for line in table[2:]]
    # The heavier box is h1 (the paper's order), whatever the file's order.
    assert labels.index("min h heavy box (h1) [m^2]") < labels.index("min h light box (h2) [m^2]")
    assert all(line.split("|")[2].strip() == "n/a" for line in table[2:]
               if line.startswith("| time to goal"))
