"""``safewalk bench``: the real-time factor of the whole stack against raw physics."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

from safewalk.runner.episode import Episode
from safewalk.scenario import Scenario


def bench(scenario: Scenario, seconds: float = 5.0, repeats: int = 3) -> dict[str, Any]:
    """Real-time factor of the whole stack and of raw ``mj_step`` on the same scene.

    The machine is shared and noisy, so the two are measured in turn ``repeats`` times (stack,
    then raw physics continued from the stack's final state, so the contacts are alike) and the
    medians are reported, with the median of the pairwise ratios. A short run first compiles the
    numba kernels (their cache makes that instant after the first use on a machine).

    Args:
        scenario: Scenario whose scene and controller are timed.
        seconds: Simulated seconds per measurement.
        repeats: Number of stack/raw pairs.

    Returns:
        ``rtf_stack``, ``rtf_raw``, ``ratio`` (medians), per-tick costs and the loop rates.
    """
    Episode(replace(scenario, duration_s=0.01)).run()  # JIT warm-up, not timed
    timed = replace(scenario, duration_s=seconds)
    stack, raw, status = [], [], []
    for _ in range(repeats):
        episode = Episode(timed)
        summary = episode.run()
        stack.append(summary["sim_time_s"] / summary["wall_time_s"])
        status.append(summary["status"])
        m, d = episode.model, episode.data
        n = round(seconds / m.opt.timestep)
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        raw.append(n * m.opt.timestep / (time.perf_counter() - start))
    ratios = [r / s for r, s in zip(raw, stack, strict=True)]
    rtf_stack, rtf_raw = float(np.median(stack)), float(np.median(raw))
    pd_hz = timed.controller.rates.pd_hz
    return {
        "rtf_stack": rtf_stack,
        "rtf_raw": rtf_raw,
        "ratio": float(np.median(ratios)),
        "rtf_stack_min_max": [min(stack), max(stack)],
        "rtf_raw_min_max": [min(raw), max(raw)],
        "repeats": repeats,
        "status": status,
        "pd_hz": scenario.controller.rates.pd_hz,
        "planner_hz": scenario.controller.rates.planner_hz,
        "us_per_tick_stack": 1e6 / (rtf_stack * pd_hz),
        "us_per_tick_raw": 1e6 / (rtf_raw * pd_hz),
    }
