"""Monte Carlo sweeps: many randomised episodes of one scenario, every method on the same draws.

``safewalk sweep`` calls :func:`run_sweep`. Episode ``i`` of a sweep with seed ``S`` has the seed
:func:`episode_seed` ``(S, i)``; that seed alone fixes both the draw (:func:`draw_episode`) and
the episode's own randomness, and every method runs on it, so methods are compared on identical
worlds. What is drawn, and from which ranges, is a :class:`safewalk.scenario.Randomization`,
read from the scenario file's optional ``[randomize]`` table and ``--set randomize.KEY=VALUE``
by :func:`safewalk.scenario.load_sweep_scenario`.

Output directory::

    sweep.json      the sweep's definition (base scenario, randomisation, n, methods, seed);
                    --resume refuses a directory written by a different sweep
    episodes.jsonl  one JSON object per finished (episode, method): its episode index, method,
                    seed, drawn ``params`` and the runner's summary fields
    report.json     per method: success, fall, primary-CBF violation and mass-order rates with
    report.md       95 % Wilson intervals, median time to goal, success binned by mass ratio
                    and by friction
    success_vs_mass_ratio.png, success_vs_friction.png

Modules: :mod:`~.draws` (seeds and draws), :mod:`~.records` (the crash-safe episode store),
:mod:`~.report` (statistics, tables and plots), :mod:`~.backends` (local worker processes or
Ray) and :mod:`~.run` (orchestration, resuming, SIGINT).

This package does not import MuJoCo: the episodes run in the workers, and the report and draws
are pure Python and NumPy.
"""

from safewalk.experiments.sweep.backends import BACKENDS
from safewalk.experiments.sweep.draws import draw_episode, episode_seed
from safewalk.experiments.sweep.records import (
    EPISODES_FILE,
    WALL_TIME_FIELDS,
    SweepError,
    read_records,
)
from safewalk.experiments.sweep.report import summarize, wilson_interval, write_report
from safewalk.experiments.sweep.run import SWEEP_FILE, SweepResult, run_sweep

__all__ = [
    "BACKENDS",
    "EPISODES_FILE",
    "SWEEP_FILE",
    "WALL_TIME_FIELDS",
    "SweepError",
    "SweepResult",
    "draw_episode",
    "episode_seed",
    "read_records",
    "run_sweep",
    "summarize",
    "wilson_interval",
    "write_report",
]
