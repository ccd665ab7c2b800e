"""Closed-loop episodes: the simulation loop, its metrics and summary, results, the bench.

``run_episode`` is what ``safewalk run`` calls; ``Episode`` is one run, ``write_result`` writes a
run's result set, ``bench`` times the stack against raw physics.
"""

from safewalk.runner.bench import bench
from safewalk.runner.episode import Episode
from safewalk.runner.results import RecorderFactory, episode_arrays, run_episode, write_result

__all__ = ["Episode", "RecorderFactory", "bench", "episode_arrays", "run_episode",
           "write_result"]
