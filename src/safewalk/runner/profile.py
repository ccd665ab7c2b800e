"""Where the time of an episode goes: exclusive wall time per stage of the loop.

`StageProfiler` wraps the bound methods of an episode's stages (instance attributes shadow the
class's, so nothing in the hot path knows it is measured) with a timer that charges each
interval of wall time to the innermost running stage: the stages' times sum to the episode's
wall time exactly, the loop's own bookkeeping being the ``runner loop`` stage. Each wrapper
costs about half a microsecond, which lands in the stage it wraps; `profile_episode` reports
the run's real-time factor with the wrappers on, beside an unwrapped run's.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

from safewalk.runner.episode import Episode

LOOP = "runner loop"
"""What no wrapped stage covers: the episode loop, pushes, progress."""

# Stage → (object path from the episode, method names). Order is the report's order.
STAGES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    # The joint PD runs inside the physics step (safewalk.robots.servos).
    ("physics and joint PD", "", ("_step1", "_step2", "_steps")),
    ("robot state", "controller.robot", ("update",)),
    ("perception", "controller.behaviour_stage", ("perceive",)),
    ("estimation", "controller.interaction", ("update", "finish_box")),
    ("safety planner", "controller.behaviour.safety", ("step",)),
    ("behaviour", "controller.behaviour", ("command", "kick_finished")),
    ("stepping", "controller.stepping", ("preimpact", "plan", "touchdown", "start_step")),
    ("gait clock and swing", "controller.gait",
     ("advance", "switch_stance", "start_swing", "swing_reference", "shift_reference")),
    ("whole-body solve", "controller.wbc", ("single_support", "double_support")),
    ("control tick glue", "controller", ("tick",)),
    ("servo commands", "controller", ("_command_servos", "read_motors")),
    ("metrics and logging", "account", ("update",)),
    ("fall and divergence checks", "", ("_check",)),
)


class StageProfiler:
    """Exclusive wall time [ns] and call counts per stage."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[str] = []
        self._current = LOOP
        self._last = 0

    def start(self) -> None:
        """Begin charging time to the loop stage."""
        self._current = LOOP
        self._stack.clear()
        self._last = time.perf_counter_ns()

    def stop(self) -> None:
        """Charge the time since the last event and stop."""
        self._charge(time.perf_counter_ns())

    def _charge(self, now: int) -> None:
        self.ns[self._current] = self.ns.get(self._current, 0) + now - self._last
        self._last = now

    def wrap(self, stage: str, function: Callable[..., Any]) -> Callable[..., Any]:
        """``function`` timed as ``stage`` (its callees' wrapped stages excluded)."""

        @functools.wraps(function)
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._charge(time.perf_counter_ns())
            self._stack.append(self._current)
            self._current = stage
            self.calls[stage] = self.calls.get(stage, 0) + 1
            try:
                return function(*args, **kwargs)
            finally:
                self._charge(time.perf_counter_ns())
                self._current = self._stack.pop()

        return timed

    def instrument(self, episode: Episode) -> None:
        """Wrap the stages of ``episode`` (before it runs)."""
        for stage, path, methods in STAGES:
            owner: Any = episode
            for part in filter(None, path.split(".")):
                owner = getattr(owner, part)
            if owner is None:
                continue
            for name in methods:
                setattr(owner, name, self.wrap(stage, getattr(owner, name)))


def profile_episode(episode: Episode) -> tuple[dict[str, Any], StageProfiler]:
    """Run ``episode`` with its stages timed.

    Returns:
        The summary and the profiler.
    """
    profiler = StageProfiler()
    profiler.instrument(episode)
    profiler.start()
    summary = episode.run()
    profiler.stop()
    return summary, profiler


def stage_table(profiler: StageProfiler, ticks: int) -> list[tuple[str, float, float]]:
    """(stage, µs per simulation step, share of the total) in report order."""
    total = sum(profiler.ns.values())
    order = [stage for stage, _, _ in STAGES] + [LOOP]
    return [(stage, profiler.ns.get(stage, 0) / 1e3 / ticks, profiler.ns.get(stage, 0) / total)
            for stage in order if stage in profiler.ns]
