"""The push-capability study (``safewalk.experiments.capability``): its draws and its verdict."""

import pytest

from safewalk.experiments import capability
from safewalk.geometry import GRAVITY
from safewalk.scenario import load_scenario


@pytest.mark.parametrize("seed", range(6))
def test_the_lighter_box_slides_at_the_prescribed_force(seed):
    scenario = capability.scenario_for(load_scenario("paper"), 35.0, seed)
    heavy, light = scenario.obstacles
    assert light.friction * light.mass_kg * GRAVITY == pytest.approx(35.0)
    assert 0.3 <= light.friction <= 0.6 and heavy.mass_kg == capability.HEAVY_KG
    assert heavy.position[1] * light.position[1] < 0  # on opposite sides of the path
    cfg = scenario.controller
    assert cfg.safety.priority == ("heavy", "light") and not cfg.route.enabled


def test_the_capability_is_the_largest_force_before_the_first_fall(monkeypatch):
    def fake(base, force_n, seed):
        status = "fell" if force_n >= 50.0 and seed == 1 else "reached"
        return {"force_n": force_n, "seed": seed, "status": status, "light_moved_m": 0.3,
                "detail": ""}

    monkeypatch.setattr(capability, "run_sample", fake)
    report = capability.study([60.0, 20.0, 40.0, 50.0], n=3, workers=1)
    assert report["capability_n"] == 40.0 and report["next_force_n"] == 50.0
    rows = {row["force_n"]: row for row in report["forces"]}
    assert list(rows) == [20.0, 40.0, 50.0, 60.0]
    assert rows[50.0]["statuses"] == {"fell": 1, "reached": 2}
    assert rows[50.0]["fall_rate"] == pytest.approx(1 / 3)
    low, high = rows[20.0]["fall_ci95"]
    assert low == 0.0 and 0.0 < high < 1.0


def test_a_fall_at_the_smallest_force_leaves_no_capability(monkeypatch):
    monkeypatch.setattr(capability, "run_sample", lambda base, f, s: {
        "force_n": f, "seed": s, "status": "fell", "light_moved_m": 0.0, "detail": ""})
    report = capability.study([10.0, 20.0], n=1, workers=1)
    assert report["capability_n"] is None and report["next_force_n"] == 10.0
