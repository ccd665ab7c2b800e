"""What a sweep randomises: the ``[randomize]`` table of a scenario file.

A sweep (``safewalk sweep``) draws each episode's world from ranges around a base scenario. The
ranges are a :class:`Randomization`: its defaults, changed by an optional ``[randomize]`` table
of the scenario file and by ``--set randomize.KEY=VALUE``::

    [randomize]
    mass_kg = [2.0, 30.0]      # box masses, uniform [kg] ...
    min_mass_ratio = 1.5       # ... with the heaviest >= 1.5 x every other box
    friction = [0.3, 0.6]      # box-floor Coulomb coefficient, uniform per box
    push_probability = 0.5     # chance of one horizontal pelvis push per episode

:func:`load_sweep_scenario` reads it with the scenario loader itself (the same document, the
same overrides, the same binder), so a mistake in the table is worded and placed exactly as in
the rest of the file. The draws themselves are :func:`safewalk.experiments.sweep.draw_episode`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from safewalk.ranges import Range, positive
from safewalk.scenario.binder import check_ranges
from safewalk.scenario.errors import ScenarioError
from safewalk.scenario.loader import read_document
from safewalk.scenario.schema import (
    MAX_BOX_MASS_KG,
    MAX_DURATION_S,
    MAX_FRICTION,
    MAX_POSITION_NOISE_M,
    MAX_PUSH_FORCE_N,
    MAX_VELOCITY_NOISE_MPS,
    MAX_YAW_NOISE_RAD,
    Scenario,
)

__all__ = ["Randomization", "load_sweep_scenario"]

_TABLE = "randomize"
"""The scenario file's table (and the ``--set`` prefix) of the randomisation."""

_RANGES = {
    "mass_kg": positive(MAX_BOX_MASS_KG, "kg"), "min_mass_ratio": Range(1.0, math.inf),
    "position_jitter_m": Range(0.0, 1.0, "m"), "yaw_jitter_deg": Range(0.0, 180.0, "deg"),
    "friction": Range(0.0, MAX_FRICTION), "noise_level": Range(0.0, math.inf),
    "position_noise_m": Range(0.0, MAX_POSITION_NOISE_M, "m"),
    "velocity_noise_mps": Range(0.0, MAX_VELOCITY_NOISE_MPS, "m/s"),
    "yaw_noise_deg": Range(0.0, 180.0, "deg"), "push_probability": Range(0.0, 1.0),
    "push_force_n": Range(0.0, MAX_PUSH_FORCE_N, "N"),
    "push_start_s": Range(0.0, MAX_DURATION_S, "s"),
    "push_duration_s": positive(MAX_DURATION_S, "s"), "start_jitter_m": Range(0.0, 1.0, "m"),
    "start_yaw_jitter_deg": Range(0.0, 180.0, "deg"),
}
"""The accepted range of every field (of each end, for the ``(low, high)`` pairs)."""


@dataclass(frozen=True)
class Randomization:
    """What a sweep draws for each episode, and from which ranges (all uniform).

    Ranges are ``(low, high)`` pairs; a jitter ``j`` is uniform in ``[-j, j]``.

    Attributes:
        mass_kg: Range of every box's mass [kg]. The draws are dealt out in the order of the
            base scenario's masses, so its heaviest box (``heavy`` of ``paper``) stays the
            heaviest.
        min_mass_ratio: The heaviest box weighs at least this times every other box [-];
            draws that break it are redrawn.
        shuffle_positions: Put the boxes' positions in a random order (for two boxes: which
            side the heavier one is on).
        position_jitter_m: Jitter of each box centre's x and y [m].
        yaw_jitter_deg: Jitter of each box's yaw [deg].
        friction: Range of each box's box-floor Coulomb coefficient [-].
        noise_level: Range of the perception noise level ℓ [-]; the drawn perception noise is
            the scenario's ``[perception]`` plus ℓ times the three reference deviations below.
        position_noise_m: Box position noise at ℓ = 1 (standard deviation) [m].
        velocity_noise_mps: Box velocity noise at ℓ = 1 [m/s].
        yaw_noise_deg: Box yaw noise at ℓ = 1 [deg].
        push_probability: Chance of one extra horizontal pelvis push in an episode [-].
        push_force_n: Range of the push's magnitude [N]; its direction is uniform.
        push_start_s: Range of the push's start time [s].
        push_duration_s: Length of the push [s].
        start_jitter_m: Jitter of the start position's x and y [m].
        start_yaw_jitter_deg: Jitter of the start heading [deg].
    """

    mass_kg: tuple[float, float] = (2.0, 30.0)
    min_mass_ratio: float = 1.5
    shuffle_positions: bool = True
    position_jitter_m: float = 0.05
    yaw_jitter_deg: float = 10.0
    friction: tuple[float, float] = (0.3, 0.6)
    noise_level: tuple[float, float] = (0.0, 1.0)
    position_noise_m: float = 0.01
    velocity_noise_mps: float = 0.05
    yaw_noise_deg: float = 1.0
    push_probability: float = 0.0
    push_force_n: tuple[float, float] = (20.0, 80.0)
    push_start_s: tuple[float, float] = (1.0, 10.0)
    push_duration_s: float = 0.2
    start_jitter_m: float = 0.02
    start_yaw_jitter_deg: float = 2.0

    def __post_init__(self) -> None:
        for name in ("mass_kg", "friction", "noise_level", "push_force_n", "push_start_s"):
            value = getattr(self, name)
            # The binder fixes the length when reading a table; a pair built in Python is not.
            if len(value) != 2:
                raise ScenarioError(f"expected [low, high], got {list(value)}", path=(name,))
        check_ranges(self, _RANGES)
        for name in ("mass_kg", "friction", "noise_level", "push_force_n", "push_start_s"):
            low, high = getattr(self, name)
            if low > high:
                raise ScenarioError(f"expected low <= high, got {[low, high]}", path=(name,))
        low, high = self.mass_kg
        if self.min_mass_ratio > 1.0 and not high > self.min_mass_ratio * low:
            raise ScenarioError(
                f"expected a ratio below max / min of {_TABLE}.mass_kg = {high / low:.4g}, "
                f"got {self.min_mass_ratio!r}",
                path=("min_mass_ratio",), related=(("mass_kg",),),
            )

    def check(self, scenario: Scenario) -> None:
        """Check the ranges against a base scenario (limits that depend on it).

        The errors are at the key paths of a scenario file (``randomize.push_start_s``), with
        the scenario keys involved as ``related``.

        Args:
            scenario: The sweep's base scenario.

        Raises:
            ScenarioError: A push could start after the scenario ends, or the noise could
                exceed the perception limits.
        """
        if self.push_probability > 0.0 and self.push_start_s[1] >= scenario.duration_s:
            raise ScenarioError(
                f"pushes may start up to {self.push_start_s[1]:g} s, after the scenario ends "
                f"(duration_s = {scenario.duration_s:g}); lower it or set push_probability = 0",
                path=(_TABLE, "push_start_s"),
                related=(("duration_s",), (_TABLE, "push_probability")),
            )
        level = self.noise_level[1]
        base = scenario.perception
        for name, total, limit, base_key in (
            ("position_noise_m", base.position_noise_m + level * self.position_noise_m,
             MAX_POSITION_NOISE_M, "position_noise_m"),
            ("velocity_noise_mps", base.velocity_noise_mps + level * self.velocity_noise_mps,
             MAX_VELOCITY_NOISE_MPS, "velocity_noise_mps"),
            ("yaw_noise_deg", base.yaw_noise_rad + level * math.radians(self.yaw_noise_deg),
             MAX_YAW_NOISE_RAD, "yaw_noise_rad"),
        ):
            if total > limit:
                raise ScenarioError(
                    f"at the highest noise level {level:g} the perception noise "
                    f"({name}) would exceed its limit {limit:.4g}",
                    path=(_TABLE, "noise_level"),
                    related=((_TABLE, name), ("perception", base_key)),
                )


def load_sweep_scenario(
    name_or_path: str, overrides: Sequence[str] = ()
) -> tuple[Scenario, Randomization]:
    """Load a sweep's base scenario and its randomisation.

    The file is read as :func:`safewalk.scenario.load_scenario` reads it, except that an
    optional ``[randomize]`` table is read into a :class:`Randomization` (defaults for the keys
    it does not give) instead of the scenario. Overrides apply to the whole document, so
    ``randomize.push_probability=0.5`` changes the randomisation and the others the scenario.

    Args:
        name_or_path: Built-in scenario name or path to a TOML file.
        overrides: ``KEY=VALUE`` strings, VALUE in TOML.

    Returns:
        The validated scenario and randomisation.

    Raises:
        ScenarioError: An invalid scenario, an unknown ``randomize`` key (with a "did you
            mean" hint) or a value of the wrong type or out of range, naming the source, line
            and key as the scenario loader does.
    """
    document = read_document(name_or_path, overrides)
    table = document.raw.get(_TABLE, {})
    scenario = document.bind(Scenario, {k: v for k, v in document.raw.items() if k != _TABLE},
                             (), source=document.source)
    randomization = document.bind(Randomization, table, (_TABLE,))
    try:
        randomization.check(scenario)
    except ScenarioError as err:
        raise document.locate(err) from None
    return scenario, randomization
