"""The draws of a sweep: each episode's world, from its seed alone.

Episode ``i`` of a sweep with seed ``S`` has the seed :func:`episode_seed` ``(S, i)`` (the
``i``-th child of ``numpy.random.SeedSequence(S)``); that seed alone fixes both the draw
(:func:`draw_episode`) and the episode's own randomness, and every method runs on it, so methods
are compared on identical worlds. What is drawn, and from which ranges, is a
:class:`safewalk.scenario.Randomization`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safewalk.scenario import Perception, Push, Randomization, Scenario, ScenarioError

__all__ = ["draw_episode", "episode_seed"]

_DRAW_STREAM = 0x5357
"""Second word of the draw generator's seed ``[seed, _DRAW_STREAM]``: a stream of its own, apart
from the episode's ``default_rng(seed)`` and ``default_rng([seed, 1])``."""
_MAX_REDRAWS = 100
"""Draws of one episode rejected by scenario validation (overlapping boxes) before giving up."""
_MAX_MASS_TRIES = 10_000
"""Mass draws rejected by the ratio rule before giving up (only a ratio near max/min gets here)."""


def episode_seed(seed: int, episode: int) -> int:
    """The seed of one episode of a sweep: the ``episode``-th child of ``SeedSequence(seed)``.

    Args:
        seed: The sweep's seed.
        episode: Episode index, from 0.

    Returns:
        A 32-bit seed; it fixes the episode's draw and its run.
    """
    child = np.random.SeedSequence(seed, spawn_key=(episode,))
    return int(child.generate_state(1)[0])


def _draw_masses(rng: np.random.Generator, spec: Randomization, count: int) -> np.ndarray:
    """``count`` masses in descending order, the first >= min_mass_ratio × the second."""
    for _ in range(_MAX_MASS_TRIES):
        masses = np.sort(rng.uniform(*spec.mass_kg, size=count))[::-1]
        if count < 2 or masses[0] >= spec.min_mass_ratio * masses[1]:
            return masses
    raise ScenarioError(f"no masses in {list(spec.mass_kg)} kg met the ratio in "
                        f"{_MAX_MASS_TRIES} draws; lower it or widen randomize.mass_kg",
                        key="randomize.min_mass_ratio")


def _draw_params(base: Scenario, spec: Randomization, rng: np.random.Generator,
                 ) -> dict[str, Any]:
    """One draw as JSON-ready parameters (every random number is drawn, used or not)."""
    boxes = base.obstacles
    count = len(boxes)
    masses = _draw_masses(rng, spec, count)
    by_rank = sorted(range(count), key=lambda j: -boxes[j].mass_kg)  # stable: file order
    mass = np.empty(count)
    mass[by_rank] = masses
    slots = rng.permutation(count) if spec.shuffle_positions else np.arange(count)
    jitter = rng.uniform(-1.0, 1.0, size=(count, 3))
    friction = rng.uniform(*spec.friction, size=count)
    level = float(rng.uniform(*spec.noise_level))
    push_u, push_force, push_angle, push_start = (
        rng.random(), rng.uniform(*spec.push_force_n), rng.uniform(-math.pi, math.pi),
        rng.uniform(*spec.push_start_s))
    start_jitter = rng.uniform(-1.0, 1.0, size=3)

    obstacles = {}
    for j, box in enumerate(boxes):
        x, y = boxes[slots[j]].position
        obstacles[box.name] = {
            "position": [float(x + spec.position_jitter_m * jitter[j, 0]),
                         float(y + spec.position_jitter_m * jitter[j, 1])],
            "yaw": float(box.yaw + math.radians(spec.yaw_jitter_deg) * jitter[j, 2]),
            "mass_kg": float(mass[j]),
            "friction": float(friction[j]),
        }
    noise = base.perception
    push = None
    if push_u < spec.push_probability:
        push = {"start_s": float(push_start), "duration_s": spec.push_duration_s,
                "force_n": [float(push_force * math.cos(push_angle)),
                            float(push_force * math.sin(push_angle)), 0.0]}
    return {
        "obstacles": obstacles,
        "heavier": boxes[by_rank[0]].name if count else None,
        "mass_ratio": float(masses[0] / masses[1]) if count >= 2 else None,
        "mean_friction": float(friction.mean()) if count else None,
        "noise_level": level,
        "perception": {
            "position_noise_m": noise.position_noise_m + level * spec.position_noise_m,
            "velocity_noise_mps": noise.velocity_noise_mps + level * spec.velocity_noise_mps,
            "yaw_noise_rad": noise.yaw_noise_rad + level * math.radians(spec.yaw_noise_deg),
        },
        "push": push,
        "start": [float(base.start[0] + spec.start_jitter_m * start_jitter[0]),
                  float(base.start[1] + spec.start_jitter_m * start_jitter[1])],
        "start_yaw": float(base.start_yaw
                           + math.radians(spec.start_yaw_jitter_deg) * start_jitter[2]),
    }


def _apply_params(base: Scenario, params: Mapping[str, Any]) -> Scenario:
    """The base scenario with drawn parameters (validated: raises ScenarioError)."""
    obstacles = tuple(
        dataclasses.replace(box, position=tuple(p["position"]), yaw=p["yaw"],
                            mass_kg=p["mass_kg"], friction=p["friction"])
        for box, p in ((box, params["obstacles"][box.name]) for box in base.obstacles))
    push = params["push"]
    extra = (Push(push["start_s"], push["duration_s"], tuple(push["force_n"])),) if push else ()
    return dataclasses.replace(
        base, obstacles=obstacles, pushes=base.pushes + extra,
        perception=Perception(**params["perception"]), start=tuple(params["start"]),
        start_yaw=params["start_yaw"])


def draw_episode(base: Scenario, spec: Randomization, seed: int,
                 ) -> tuple[Scenario, dict[str, Any]]:
    """Draw one episode's world: deterministic in ``seed``.

    A draw the scenario rejects (boxes overlapping each other or the start, the goal inside a
    box) is replaced by the next draw of the same generator.

    Args:
        base: The sweep's base scenario.
        spec: What to draw and from which ranges.
        seed: The episode's seed (:func:`episode_seed`).

    Returns:
        The drawn scenario and the drawn parameters (JSON-ready: per box position, yaw, mass
        and friction; ``heavier`` box name, ``mass_ratio`` heaviest / second, ``mean_friction``,
        ``noise_level``, ``perception``, ``push`` or None, ``start``, ``start_yaw``).

    Raises:
        ScenarioError: No valid draw in ``_MAX_REDRAWS`` attempts.
    """
    rng = np.random.default_rng([seed, _DRAW_STREAM])
    error: ScenarioError | None = None
    for _ in range(_MAX_REDRAWS):
        params = _draw_params(base, spec, rng)
        try:
            return _apply_params(base, params), params
        except ScenarioError as err:
            error = err
    raise ScenarioError(f"no valid draw in {_MAX_REDRAWS} attempts for seed {seed} (last: "
                        f"{error}); lower the position jitter", key="randomize")
