"""Sweep draws: seeds, reproducible draws within the ranges, redraws, pushes."""

import dataclasses
import json
import math

import pytest

from safewalk.experiments.sweep import draw_episode, episode_seed
from safewalk.scenario import Randomization, ScenarioError, load_scenario


def test_episode_seeds_are_deterministic_and_distinct():
    seeds = [episode_seed(0, i) for i in range(50)]
    assert seeds == [episode_seed(0, i) for i in range(50)]
    assert len(set(seeds)) == 50
    assert episode_seed(1, 0) != episode_seed(0, 0)


def test_draws_are_reproducible_and_respect_the_ranges():
    base = load_scenario("paper")
    spec = Randomization()
    slots = [box.position for box in base.obstacles]
    sides = set()
    draws = []
    for i in range(40):
        seed = episode_seed(3, i)
        scenario, params = draw_episode(base, spec, seed)
        assert draw_episode(base, spec, seed) == (scenario, params)
        draws.append(json.dumps(params, sort_keys=True))
        boxes = {box.name: box for box in scenario.obstacles}
        heavy, light = boxes["heavy"], boxes["light"]
        assert params["heavier"] == "heavy"
        assert 2.0 <= light.mass_kg and heavy.mass_kg <= 30.0
        assert heavy.mass_kg >= 1.5 * light.mass_kg
        assert params["mass_ratio"] == pytest.approx(heavy.mass_kg / light.mass_kg)
        for box in scenario.obstacles:
            assert 0.3 <= box.friction <= 0.6
            assert abs(box.yaw) <= math.radians(10.0) + 1e-12
            assert min(max(abs(box.position[0] - x), abs(box.position[1] - y))
                       for x, y in slots) <= 0.05 + 1e-12
            assert params["obstacles"][box.name]["mass_kg"] == box.mass_kg
        assert max(abs(a - b) for a, b in zip(scenario.start, base.start, strict=True)) <= 0.02
        assert abs(scenario.start_yaw - base.start_yaw) <= math.radians(2.0) + 1e-12
        assert 0.0 <= params["noise_level"] <= 1.0
        assert scenario.perception.position_noise_m == pytest.approx(0.01 * params["noise_level"])
        assert scenario.pushes == base.pushes and params["push"] is None
        assert scenario.duration_s == base.duration_s and scenario.goal == base.goal
        sides.add(heavy.position[1] > 0)
    assert sides == {True, False}  # the heavy box is drawn on both sides
    assert len(set(draws)) == len(draws)
    other = [json.dumps(draw_episode(base, spec, episode_seed(4, i))[1], sort_keys=True)
             for i in range(40)]
    assert not set(other) & set(draws)


def test_overlapping_draws_are_redrawn():
    base = load_scenario("paper", ["obstacles.heavy.position=[1.0,-0.16]",
                                   "obstacles.light.position=[1.0,0.16]"])
    spec = Randomization(position_jitter_m=0.05, shuffle_positions=False)
    for i in range(30):
        # Centres 0.32 m apart ± 0.1: without redraws about a third of the draws would overlap.
        _, params = draw_episode(base, spec, episode_seed(0, i))
        assert draw_episode(base, spec, episode_seed(0, i))[1] == params
        (xa, ya), (xb, yb) = (params["obstacles"][name]["position"] for name in ("heavy", "light"))
        assert math.hypot(xa - xb, ya - yb) >= 0.3 - 1e-9  # the 0.3 m cubes' inscribed disks


def test_pushes_are_drawn_in_range():
    base = load_scenario("paper")
    spec = Randomization(push_probability=1.0, push_force_n=(30.0, 50.0),
                         push_start_s=(2.0, 3.0), push_duration_s=0.1)
    for i in range(10):
        scenario, params = draw_episode(base, spec, episode_seed(0, i))
        (push,) = scenario.pushes
        assert 2.0 <= push.start_s <= 3.0 and push.duration_s == 0.1
        assert 30.0 <= math.hypot(*push.force_n) <= 50.0 and push.force_n[2] == 0.0
        assert params["push"]["force_n"] == list(push.force_n)
    with pytest.raises(ScenarioError, match=r"randomize\.push_start_s"):
        spec.check(dataclasses.replace(base, duration_s=2.5))
