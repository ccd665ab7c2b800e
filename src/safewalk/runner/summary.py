"""The summary of a finished episode: what ``summary.json`` holds (see the README's Outputs).

Built from the episode's account (metrics and force samples), the controller's last
`TickRecord`, its `Composition` and the interaction stage's report, and the final simulation
state.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

import safewalk
from safewalk.behaviour.detour import DetourReport
from safewalk.control.record import Composition, TickRecord
from safewalk.estimation.interaction import InteractionReport, push_decision
from safewalk.geometry import quat_yaw, wrap_angle
from safewalk.runner.metrics import EpisodeAccount
from safewalk.scenario import Scenario
from safewalk.world.contacts import ContactEvent
from safewalk.world.scene import Scene

DOB_PLANES = ("sagittal", "lateral")


def build_summary(scenario: Scenario, method: str, seed: int, status: str, wall: float,
                  scene: Scene, data: mujoco.MjData, account: EpisodeAccount,
                  record: TickRecord | None, composition: Composition,
                  report: InteractionReport | None, barrier_thresholds: list[float],
                  box_radii: list[float], detour: DetourReport | None = None
                  ) -> dict[str, Any]:
    """The summary dict of an episode that ended with ``status`` after ``wall`` seconds."""
    metrics = account.metrics
    final_yaw = quat_yaw(data.qpos[3:7])
    # The heading to end with: the goal's, else the heading the controller walked with last.
    final_heading = (scenario.goal_yaw if scenario.goal_yaw is not None
                     else record.heading if record is not None else scenario.start_yaw)
    goal_error = float(np.linalg.norm(data.qpos[0:2] - np.asarray(scenario.goal)))
    yaw_errors = np.abs(np.asarray(metrics.yaw_errors)) if metrics.yaw_errors else np.zeros(1)
    displacement = {
        name: float(np.linalg.norm(data.xpos[body][:2] - np.asarray(o.position)))
        for name, body, o in zip(scene.box_names, scene.box_bodies, scenario.obstacles,
                                 strict=True)
    }
    return {
        "scenario": scenario.name,
        "method": method,
        "seed": seed,
        "status": status,
        "reached_goal": status == "reached",
        "fell": status == "fell",
        "goal_error_m": goal_error,
        "distance_walked_m": float(np.linalg.norm(data.qpos[0:2] - np.asarray(scenario.start))),
        "time_to_goal_s": metrics.reached_time,
        "standing_time_s": metrics.standing_time,
        "sim_time_s": float(data.time),
        "wall_time_s": wall,
        "real_time_factor": float(data.time) / wall if wall > 0 else None,
        "max_step_length_x_m": max((abs(s) for s in metrics.step_lengths_x), default=0.0),
        "n_steps": len(metrics.step_lengths_x),
        "yaw_error_max_rad": float(yaw_errors.max()),
        "yaw_error_rms_rad": float(np.sqrt(np.mean(yaw_errors ** 2))),
        "yaw_error_pushing": yaw_error_pushing(account.log["t"], metrics.yaw_errors,
                                               account.contacts.events),
        "final_yaw_rad": final_yaw,
        "heading_error_final_rad": wrap_angle(final_yaw - final_heading),
        "min_h": _finite(metrics.min_h),
        "min_h_probing": _finite(metrics.min_h_probing),
        "min_h_planner": _finite(metrics.min_h_planner),
        "min_clearance_m": _finite(metrics.min_clearance),
        "min_clearance_probing_m": _finite(metrics.min_clearance_probing),
        "max_tracking_lag_m": _finite(metrics.max_tracking_lag),
        "barrier_margins_m2": _barrier_margins(scene, box_radii, barrier_thresholds,
                                               composition),
        "safety_filter": composition.safety_filter,
        "filter_status_counts": dict(sorted(metrics.filter_status.items())),
        "max_filter_slack": metrics.max_slack,
        "priority": [scene.box_names[i] for i in report.order] if report is not None else [],
        "dob": _dob_summary(composition, account),
        "mass_estimates_kg": _mass_estimates(scene, report),
        "mass_estimates_by_method": _mass_estimates_by_method(scene, report),
        "push_decisions": _push_decisions(scenario, report),
        "force_estimate": force_quality(account.force_samples),
        "probe_done_time_s": record.probe_done_s if record is not None else None,
        "route": _route_summary(scene, detour),
        "true_masses_kg": {o.name: o.mass_kg for o in scenario.obstacles},
        "obstacle_displacement_m": displacement,
        "contacts": [event.as_dict() for event in account.contacts.events],
        "contacts_dropped": account.contacts.dropped,
        "contact_impulse_ns": account.contacts.totals(),
        "saturation_fraction": metrics.saturated_ticks / max(metrics.ticks, 1),
        "max_joint_torque_nm": float(metrics.max_torque.max()),
        "max_joint_torque_per_motor_nm": metrics.max_torque.round(2).tolist(),
        "pushes": [{"start_s": p.start_s, "duration_s": p.duration_s,
                    "force_n": list(p.force_n)} for p in scenario.pushes],
        "rates_hz": {"pd": composition.pd_hz, "planner": composition.control_hz,
                     "behaviour": composition.behaviour_hz, "safety": composition.safety_hz},
        "versions": {"safewalk": safewalk.__version__, "mujoco": mujoco.__version__,
                     "python": platform.python_version(), "numpy": np.__version__},
    }


def _push_decisions(scenario: Scenario, report: InteractionReport | None
                    ) -> dict[str, dict[str, Any]]:
    """Each box's push decision (`push_decision`) at the episode's end; {} without probing."""
    if report is None:
        return {}
    safety = scenario.controller.safety
    return {o.name: push_decision(o.friction, report.estimates.get(i), safety.push_capability_n,
                                  safety.push_sigmas)._asdict() | {"sigmas": safety.push_sigmas}
            for i, o in enumerate(scenario.obstacles)}


def _blocked_by(summary: dict[str, Any], walls: list[str]) -> str:
    """What closes the way: the walls and each box held hard, with its push decision."""
    parts = [f"walls {', '.join(walls)}"] if walls else []
    decisions = summary["push_decisions"]
    for name in summary["route"]["held_hard"]:
        d = decisions.get(name)
        if d is None:
            parts.append(f"'{name}' (the primary barrier)")
        elif d["slide_force_n"] is None:
            parts.append(f"'{name}' (mass unknown)")
        else:
            std = (f" ± {d['slide_force_std_n']:.0f}" if d["slide_force_std_n"] is not None
                   else "")
            parts.append(f"'{name}' (slides at {d['slide_force_n']:.0f}{std} N, "
                         f"{'within' if d['push'] else 'beyond'} the {d['capability_n']:g} N "
                         f"capability)")
    return "; ".join(parts) if parts else "nothing named"


def _route_summary(scene: Scene, detour: DetourReport | None) -> dict[str, Any] | None:
    """The detour stage's record, boxes by name; None without the stage."""
    if detour is None:
        return None
    return {"engaged_s": detour.engaged_s, "trigger": detour.trigger,
            "blocked": detour.blocked,
            "blocked_since_s": detour.blocked_since_s,
            "routed_round": [scene.box_names[i] for i in detour.routed_round],
            "held_hard": [scene.box_names[i] for i in detour.held_hard],
            "replans": detour.replans, "waypoints": [list(w) for w in detour.waypoints]}


def status_detail(status: str, reason: str, fault: dict[str, Any] | None, t: float,
                  summary: dict[str, Any], walls: list[str] | None = None) -> str:
    """One line saying why the run ended at time ``t`` [s] (``walls``: the scene's names)."""
    if status == "diverged" and fault is not None:
        return f"diverged at {fault['time_s']:.3f} s in {fault['layer']}: {fault['message']}"
    if status == "fell":
        return f"fell at {t:.3f} s: {reason}{_fall_contacts(summary, t)}"
    if status == "blocked":
        route = summary["route"]
        return (f"blocked: from {route['blocked_since_s']:.2f} s no route to the goal clears "
                f"what may not be pushed ({_blocked_by(summary, walls or [])}); stood "
                f"{summary['goal_error_m']:.3f} m from the goal to {t:.2f} s")
    if status == "reached":
        return (f"reached the goal at {summary['time_to_goal_s']:.2f} s; final error "
                f"{summary['goal_error_m']:.3f} m at {t:.2f} s")
    return (f"ran {t:.2f} s without reaching the goal (final error "
            f"{summary['goal_error_m']:.3f} m)")


PUSH_SETTLE_S = 1.0
"""How long after the last robot–box contact of navigation the push window still runs [s]."""


def yaw_error_pushing(times: Sequence[float], yaw_errors: Sequence[float],
                      events: Sequence[ContactEvent]) -> dict[str, Any] | None:
    """The heading error while the robot pushes: what the paper's DOB is said to shrink.

    The push window runs from the first robot–box contact after probing (contact truth,
    phase ``navigation``) to ``PUSH_SETTLE_S`` after the last one ends; over the logged
    samples ψ − ψ_ref inside it, the largest |error| and the RMS.

    Args:
        times: Log sample times [s].
        yaw_errors: Wrapped yaw error at each sample [rad].
        events: The episode's robot–box contact events.

    Returns:
        ``max_rad``, ``rms_rad``, ``window_s`` ([start, end]) and ``samples``; None when the
        robot touched no box after probing.
    """
    pushes = [e for e in events if e.phase == "navigation"]
    if not pushes:
        return None
    start = min(e.start_s for e in pushes)
    end = max(e.end_s for e in pushes) + PUSH_SETTLE_S
    t = np.asarray(times, float)
    inside = np.abs(np.asarray(yaw_errors, float)[(t >= start) & (t <= end)])
    if inside.size == 0:
        return None
    return {"max_rad": float(inside.max()), "rms_rad": float(np.sqrt(np.mean(inside ** 2))),
            "window_s": [round(start, 3), round(end, 3)], "samples": int(inside.size)}


FALL_CONTACT_WINDOW_S = 2.0
"""How long before a fall a robot–box contact is named in its status detail [s]."""


def _recent_contacts(summary: dict[str, Any], t: float) -> list[dict[str, Any]]:
    """The contact events of ``summary`` that ended within ``FALL_CONTACT_WINDOW_S`` of ``t``."""
    return [e for e in summary["contacts"] if e["end_s"] >= t - FALL_CONTACT_WINDOW_S]


def _fall_contacts(summary: dict[str, Any], t: float) -> str:
    """The robot–box contacts of the last ``FALL_CONTACT_WINDOW_S`` before a fall at ``t``.

    The last three, as "; before it: …", or that there was none; "" in a scene without boxes.
    """
    if not summary["contact_impulse_ns"]:
        return ""  # no boxes
    recent = _recent_contacts(summary, t)
    if not recent:
        return f"; no robot-box contact in the {FALL_CONTACT_WINDOW_S:g} s before"
    parts = [f"{e['leg_role'] + ' ' if e['leg_role'] else ''}{e['body']} on '{e['box']}' "
             f"{e['start_s']:.2f}-{e['end_s']:.2f} s ({e['impulse_ns']:.1f} N·s, peak "
             f"{e['peak_force_n']:.0f} N)" for e in recent[-3:]]
    return "; before it: " + ", ".join(parts)


def fall_cause(summary: dict[str, Any], t: float, probing: bool) -> dict[str, Any] | None:
    """What the robot touched in the ``FALL_CONTACT_WINDOW_S`` before a fall at ``t`` [s].

    Contact truth (for metrics only), so a sweep can count falls by cause without a replay:
    a fall while probing, after a box was touched, or with no box in contact.

    Args:
        summary: The episode summary (``fell``, ``contacts``).
        t: When the episode ended [s].
        probing: Whether the controller was still probing then.

    Returns:
        None unless the episode fell; else ``phase`` (``probing`` or ``navigation``),
        ``boxes`` (each box touched in the window: the impulse of its events [N·s]) and
        ``struck_by``: ``leg`` when a robot body other than a foot touched a box in the window,
        ``foot`` when only the feet did, None when nothing did.
    """
    if not summary["fell"]:
        return None
    recent = _recent_contacts(summary, t)
    boxes: dict[str, float] = {}
    for e in recent:
        boxes[e["box"]] = round(boxes.get(e["box"], 0.0) + e["impulse_ns"], 3)
    struck_by = None
    if recent:
        struck_by = "foot" if all(e["body"].endswith("foot") for e in recent) else "leg"
    return {"phase": "probing" if probing else "navigation", "boxes": boxes,
            "struck_by": struck_by}


def warnings(account: EpisodeAccount, report: InteractionReport | None,
             box_names: tuple[str, ...]) -> list[str]:
    """What degraded the run without ending it, one line each."""
    out = []
    metrics = account.metrics
    fallbacks = metrics.filter_status.get("fallback", 0)
    if fallbacks:
        total = sum(metrics.filter_status.values())
        out.append(f"safety filter: brake fallback on {fallbacks} of {total} planner ticks, "
                   f"first at {metrics.first_fallback_s:.3f} s")
    if report is not None:
        if report.dropped_samples:
            out.append(f"estimation: {report.dropped_samples} non-finite force samples dropped")
        for i, estimate in sorted(report.estimates.items()):
            if estimate.best.n_samples == 0 and not estimate.best.known:
                out.append(f"estimation: no contact samples for box '{box_names[i]}'; its mass "
                           "is unknown (it ranks by the unknown-first rule)")
    return out


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    """JSON-safe per-obstacle minima: None where nothing was recorded (still +inf)."""
    return {k: (v if math.isfinite(v) else None) for k, v in values.items()}


def _barrier_margins(scene: Scene, radii: list[float], thresholds: list[float],
                     composition: Composition) -> dict[str, dict[str, float]]:
    """ζ_i of each box for the true-pelvis barrier (min_h) and for the planner [m²]."""
    out = {}
    for i, (name, r) in enumerate(zip(scene.box_names, radii, strict=True)):
        out[name] = {"radius_m": r, "zeta_robot": thresholds[i] - r * r}
        if composition.planner_margins is not None:
            out[name]["zeta_planner"] = composition.planner_margins[i]
    return out


def _dob_summary(composition: Composition, account: EpisodeAccount) -> dict[str, Any] | None:
    """The observers' parameters and largest |correction|, |d̂| per plane [m]; None if off."""
    cfg = composition.dob
    if cfg is None:
        return None
    metrics = account.metrics
    return {"kind": cfg.kind, "cutoff_hz": cfg.cutoff_hz, "order": cfg.order,
            "hold": cfg.hold, "step_input": cfg.step_input,
            "max_abs_correction_m": dict(zip(DOB_PLANES, metrics.max_dob_correction,
                                             strict=True)),
            "max_abs_estimate_m": dict(zip(DOB_PLANES, metrics.max_dob_estimate,
                                           strict=True))}


def _mass_estimates(scene: Scene, report: InteractionReport | None) -> dict[str, float | None]:
    out: dict[str, float | None] = {name: None for name in scene.box_names}
    if report is not None:
        for i, e in report.estimates.items():
            out[scene.box_names[i]] = e.best.mass_kg
    return out


def _mass_estimates_by_method(scene: Scene,
                              report: InteractionReport | None) -> dict[str, dict[str, Any]]:
    if report is None:
        return {}
    return {scene.box_names[i]: {
        method: {"mass_kg": m.mass_kg, "std_kg": m.std_kg, "n_samples": m.n_samples,
                 "lower_bound_kg": m.lower_bound_kg}
        for method, m in e.by_method.items()} for i, e in report.estimates.items()}


def force_quality(samples: list[tuple]) -> dict[str, Any]:
    """Estimated vs true horizontal force on the touched box over the contact samples.

    For the paper's parts f_cm and f_imp, their blend, and the inverse-dynamics estimate:
    mean absolute error of the horizontal force and the correlation of each horizontal
    component with MuJoCo's contact force, over the samples the controller flagged as
    contact with the probed box.

    Args:
        samples: (box, true force, f_cm, f_imp, paper blend, inverse dynamics) per sample,
            forces on the box [N].

    Returns:
        The figures, JSON-ready.
    """
    if not samples:
        return {"n_samples": 0}
    true = np.array([s[1][:2] for s in samples])
    out: dict[str, Any] = {"n_samples": len(samples), "mean_true_n": true.mean(axis=0).tolist()}
    for name, column in (("centroidal", 2), ("impedance", 3), ("paper_blend", 4),
                         ("inverse_dynamics", 5)):
        est = np.array([s[column][:2] for s in samples])
        corr = [float(np.corrcoef(est[:, k], true[:, k])[0, 1])
                if np.std(true[:, k]) > 0 and np.std(est[:, k]) > 0 else None
                for k in range(2)]
        out[name] = {"mae_n": float(np.linalg.norm(est - true, axis=1).mean()),
                     "correlation_xy": corr, "mean_est_n": est.mean(axis=0).tolist()}
    # The blend weight γ of the paper's estimate that fits this run best (grid search on
    # the mean absolute error), so γ can be chosen from data rather than guessed.
    f_cm = np.array([s[2][:2] for s in samples])
    f_imp = np.array([s[3][:2] for s in samples])
    grid = np.linspace(0.0, 1.0, 21)
    maes = [float(np.linalg.norm(g * f_cm + (1 - g) * f_imp - true, axis=1).mean())
            for g in grid]
    out["best_gamma"] = float(grid[int(np.argmin(maes))])
    out["best_gamma_mae_n"] = min(maes)
    return out
