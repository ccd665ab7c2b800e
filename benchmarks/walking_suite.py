"""The walking acceptance suite: goals in 8 directions, turns in place, speeds, pushes.

Runs every case as a separate episode on a process pool and prints one table row per case::

    python benchmarks/walking_suite.py [--workers 2] [--only NAME ...] [--set KEY=VALUE ...]

The ``--set`` overrides apply to every case (for trying controller parameters).
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

CASES: dict[str, tuple[str, list[str]]] = {
    "flat": ("flat", []),
    "goal_ahead_4": ("flat", ["goal=[4.0,0.0]", "duration_s=35"]),
    "goal_behind_4": ("flat", ["goal=[-4.0,0.0]", "duration_s=40"]),
    "goal_left_4": ("flat", ["goal=[0.0,4.0]", "duration_s=40"]),
    "goal_right_4": ("flat", ["goal=[0.0,-4.0]", "duration_s=40"]),
    "goal_diag_fl_4": ("flat", ["goal=[2.83,2.83]", "duration_s=40"]),
    "goal_diag_bl_4": ("flat", ["goal=[-2.83,2.83]", "duration_s=40"]),
    "goal_diag_fr_4": ("flat", ["goal=[2.83,-2.83]", "duration_s=40"]),
    "goal_diag_br_4": ("flat", ["goal=[-2.83,-2.83]", "duration_s=40"]),
    "goal_3_1.2_turn_walking": ("flat", ["goal=[3.0,1.2]", "duration_s=25"]),
    "goal_behind_4_yaw_0": ("flat", ["goal=[-4.0,0.0]", "goal_yaw=0.0", "duration_s=45"]),
    "turn_in_place_180": ("step_in_place", ["goal_yaw=3.14159", "duration_s=12"]),
    "turn_in_place_-90": ("step_in_place", ["goal_yaw=-1.5708", "duration_s=12"]),
    "step_in_place_60s": ("step_in_place", []),
    "walk_0.3": ("walk", []),
    "walk_0.5": ("walk", ["controller.navigation.speed_max=0.5"]),
    "push_lateral_60N": ("push_lateral", []),
    "push_forward_80N": ("push_forward", []),
}


def _run(job: tuple[str, list[str]]) -> dict:
    name, extra = job
    from safewalk.runner import Episode
    from safewalk.scenario import load_scenario

    scenario_name, overrides = CASES[name]
    summary = Episode(load_scenario(scenario_name, overrides + extra)).run()
    summary["case"] = name
    return summary


def main() -> None:
    """Run the suite and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=None, choices=sorted(CASES))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    names = args.only or list(CASES)
    header = (f"{'case':18} {'status':8} {'sim s':>6} {'goal err m':>10} {'t goal s':>8} "
              f"{'dist m':>7} {'sat %':>6} {'max tau':>7} {'yaw max':>7} {'yaw end':>7} "
              f"{'head err':>8} {'rtf':>5}")
    print(header)
    with ProcessPoolExecutor(args.workers) as pool:
        for s in pool.map(_run, [(n, args.set) for n in names]):
            t_goal = s["time_to_goal_s"]
            print(f"{s['case']:18} {s['status']:8} {s['sim_time_s']:6.1f} "
                  f"{s['goal_error_m']:10.3f} {t_goal if t_goal is not None else math.nan:8.2f} "
                  f"{s['distance_walked_m']:7.2f} {100 * s['saturation_fraction']:6.2f} "
                  f"{s['max_joint_torque_nm']:7.1f} {s['yaw_error_max_rad']:7.3f} "
                  f"{s['final_yaw_rad']:7.3f} {s['heading_error_final_rad']:8.3f} "
                  f"{s['real_time_factor']:5.2f}", flush=True)


if __name__ == "__main__":
    main()
