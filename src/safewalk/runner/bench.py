"""``safewalk bench``: the real-time factor of the whole stack against raw physics.

The machine may be shared and noisy, so the stack and raw ``mj_step`` on the same scene are
measured in turn, ``repeats`` times (the stack, then raw physics continued from the stack's final
state, so that the contacts are alike), and the medians are reported with the median of the
pairwise ratios ``rtf_stack / rtf_raw``: the share of raw physics speed the stack keeps. With
``profile`` one more run of the stack, its stages timed (``safewalk.runner.profile``), says
where the time goes.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

from safewalk.runner.episode import Episode
from safewalk.runner.profile import profile_episode, stage_table
from safewalk.scenario import Scenario


def bench(scenario: Scenario, seconds: float = 5.0, repeats: int = 3, method: str = "baseline",
          profile: bool = False) -> dict[str, Any]:
    """Real-time factor of the whole stack and of raw ``mj_step`` on the same scene.

    A short run first compiles (or loads) the numba kernels, untimed.

    Args:
        scenario: Scenario whose scene and controller are timed.
        seconds: Simulated seconds per measurement.
        repeats: Number of stack/raw pairs.
        method: The control method.
        profile: Also time each stage of one more run.

    Returns:
        ``rtf_stack``, ``rtf_raw``, ``ratio`` (medians, with min and max), per-step costs, the
        loop rates and, with ``profile``, ``profile``: per stage µs per simulation step and
        share, and the profiled run's own real-time factor.
    """
    Episode(replace(scenario, duration_s=0.01), method).run()  # JIT warm-up, not timed
    timed = replace(scenario, duration_s=seconds)
    stack, raw, status = [], [], []
    for _ in range(repeats):
        episode = Episode(timed, method)
        summary = episode.run()
        stack.append(summary["sim_time_s"] / summary["wall_time_s"])
        status.append(summary["status"])
        m, d = episode.model, episode.data
        n = round(seconds / m.opt.timestep)
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        raw.append(n * m.opt.timestep / (time.perf_counter() - start))
    ratios = [s / r for s, r in zip(stack, raw, strict=True)]
    rtf_stack, rtf_raw = float(np.median(stack)), float(np.median(raw))
    pd_hz = timed.controller.rates.pd_hz
    result: dict[str, Any] = {
        "method": method,
        "rtf_stack": rtf_stack,
        "rtf_raw": rtf_raw,
        "ratio": float(np.median(ratios)),
        "rtf_stack_min_max": [min(stack), max(stack)],
        "rtf_raw_min_max": [min(raw), max(raw)],
        "ratio_min_max": [min(ratios), max(ratios)],
        "repeats": repeats,
        "status": status,
        "pd_hz": pd_hz,
        "planner_hz": timed.controller.rates.planner_hz,
        "behaviour_hz": timed.controller.rates.behaviour_hz,
        "us_per_step_stack": 1e6 / (rtf_stack * pd_hz),
        "us_per_step_raw": 1e6 / (rtf_raw * pd_hz),
    }
    if profile:
        episode = Episode(timed, method)
        summary, profiler = profile_episode(episode)
        ticks = round(summary["sim_time_s"] / episode.model.opt.timestep)
        result["profile"] = {
            "rtf_profiled": summary["sim_time_s"] / summary["wall_time_s"],
            "us_per_step": {stage: us for stage, us, _ in stage_table(profiler, ticks)},
            "share": {stage: share for stage, _, share in stage_table(profiler, ticks)},
        }
    return result
