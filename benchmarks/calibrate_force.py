"""Calibrate the force estimate's scale on boxes of known mass (one box per run).

Runs the probing on a single box of known mass, friction and side, estimates its mass with the
impulse–momentum estimator at ``force_scale = 1`` and prints the scale that makes the estimates
right (median of m_true / m̂ over the calibration boxes)::

    python benchmarks/calibrate_force.py

The shipped ``controller.estimation.force_scale`` is the value this prints. The calibration
boxes are single boxes in front of the robot, not the paper's two-box layout, and their masses
and frictions are not the evaluation's draws.
"""

from __future__ import annotations

import statistics
from concurrent.futures import ProcessPoolExecutor

CALIBRATION_BOXES = (  # (mass kg, friction, y position m)
    (8.0, 0.40, -0.4),
    (12.0, 0.50, 0.4),
    (10.0, 0.45, -0.4),
    (6.0, 0.35, 0.4),
)


def _run(box: tuple[float, float, float]) -> float | None:
    from safewalk.runner import Episode
    from safewalk.scenario import scenario_from_dict

    mass, mu, y = box
    scenario = scenario_from_dict({
        "name": "calibration", "duration_s": 12.0, "start": [0.0, 0.0], "goal": [0.0, 0.0],
        "obstacles": [{"name": "known", "position": [1.0, y], "size": [0.3, 0.3, 0.3],
                       "mass_kg": mass, "friction": mu}],
        "controller": {"probe": {"enabled": True}, "estimation": {"force_scale": 1.0}},
    })
    summary = Episode(scenario).run()
    estimate = summary["mass_estimates_by_method"].get("known", {}).get("impulse", {})
    m_hat = estimate.get("mass_kg")
    print(f"box {mass:4.1f} kg mu {mu:.2f} y {y:+.1f}: impulse estimate "
          f"{m_hat if m_hat is None else round(m_hat, 2)} kg ({summary['status']})", flush=True)
    return None if not m_hat else mass / m_hat


def main() -> None:
    """Run the calibration boxes and print the force scale."""
    with ProcessPoolExecutor(2) as pool:
        ratios = [r for r in pool.map(_run, CALIBRATION_BOXES) if r is not None]
    if not ratios:
        raise SystemExit("no calibration box gave an estimate")
    print(f"force_scale = {statistics.median(ratios):.3f} "
          f"(ratios {', '.join(f'{r:.3f}' for r in ratios)})")


if __name__ == "__main__":
    main()
