"""Closed-loop episodes: build the scene, step physics and controller, detect falls, write results.

``run_episode`` is what ``safewalk run`` calls. Each simulation step is
``mj_step1`` → pushes and controller → ``mj_step2``. The run ends at the scenario's duration or
earlier with a status: ``fell`` (pelvis below ``FALL_HEIGHT`` or a robot geom other than a foot
touching the floor), ``diverged`` (the simulation blew up: a non-finite or exploding state, or
MuJoCo flagged a bad state and reset it; or a controller layer produced a non-finite value, a
`ControlFault`). ``reached`` means the pelvis came within the goal tolerance and the robot was
still up at the end; otherwise ``timeout``.

Faults never escape as exceptions: the summary names them (``status_detail`` always says why
the run ended; ``fault`` gives the layer, time and message of a divergence) and each is logged
once as a WARNING on the ``safewalk.runner`` logger. Problems the run survives degrade it and
are listed in ``warnings`` (also logged): safety-filter brake fallbacks, force samples dropped
as non-finite, a probed box with no contact samples (its mass stays unknown).

MuJoCo's contact forces are read here for metrics only; the controller never sees them.
"""

from __future__ import annotations

import contextlib
import logging
import math
import pathlib
import platform
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

import safewalk
from safewalk.analysis.clearance import capsule_geoms, disk_clearance
from safewalk.analysis.contact import box_geoms, robot_box_forces
from safewalk.controller import BoxView, ControlFault, WalkingController
from safewalk.estimation.probe import ProbePlanner
from safewalk.io import atomic_write_json, atomic_write_npz, remove_partial_files
from safewalk.methods import method_spec
from safewalk.robot.kinematics import quat_yaw
from safewalk.safety.cbf import footprint_radius, margin_for_extent
from safewalk.safety.planner import SafetyPlanner
from safewalk.scenario import Scenario
from safewalk.world.perception import BoxObserver
from safewalk.world.scene import BoxSpec, Scene, build_scene

DOB_PLANES = ("sagittal", "lateral")
FALL_HEIGHT = 0.55  # pelvis height below which the robot has fallen [m]
DIVERGED_SPEED = 100.0  # generalised velocity magnitude that counts as divergence
LOG_RATE_HZ = 100.0
# Codes of the safety filter's status in the log (-1: no planner tick yet).
FILTER_STATUS_CODES = {"ok": 0, "relaxed": 1, "fallback": 2}
# Falls and divergence are checked every CHECK_EVERY simulation steps (5 ms at 2 kHz).
CHECK_EVERY = 10
# MuJoCo's warnings that mean the simulation became invalid. On a bad acceleration MuJoCo
# resets the state to the model's default pose and goes on, so a finite state alone is no proof.
_BAD_STATE_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQPOS: "bad qpos",
    mujoco.mjtWarning.mjWARN_BADQVEL: "bad qvel",
    mujoco.mjtWarning.mjWARN_BADQACC: "bad qacc (MuJoCo reset the state)",
    mujoco.mjtWarning.mjWARN_BADCTRL: "bad ctrl",
}

_LOG = logging.getLogger(__name__)


@dataclass
class EpisodeMetrics:
    """Running metrics of one episode (everything ``summary.json`` reports)."""

    ticks: int = 0
    saturated_ticks: int = 0
    max_torque: np.ndarray = field(default_factory=lambda: np.zeros(10))
    reached_time: float | None = None
    yaw_errors: list[float] = field(default_factory=list)
    step_lengths_x: list[float] = field(default_factory=list)
    min_h: dict[str, float] = field(default_factory=dict)
    min_h_probing: dict[str, float] = field(default_factory=dict)
    min_h_planner: dict[str, float] = field(default_factory=dict)
    min_clearance: dict[str, float] = field(default_factory=dict)
    min_clearance_probing: dict[str, float] = field(default_factory=dict)
    filter_status: dict[str, int] = field(default_factory=dict)
    first_fallback_s: float | None = None
    max_slack: float = 0.0
    max_dob_correction: np.ndarray = field(default_factory=lambda: np.zeros(2))
    max_dob_estimate: np.ndarray = field(default_factory=lambda: np.zeros(2))


class Episode:
    """One closed-loop run of a scenario.

    Args:
        scenario: Validated scenario.
        method: ``baseline`` (H-LIP + WBC); ``cbf`` adds probing and the CBF safety planner
            (both only with obstacles), ``cbf-dob`` the disturbance observer of
            ``controller.dob`` on top (without obstacles it is the baseline with the DOB).
        seed: Random seed (perception noise, jitter).
        probing: Whether the robot probes the boxes first; None: as the method does (the
            safety methods always probe, the baseline when ``controller.probe.enabled``).
    """

    def __init__(self, scenario: Scenario, method: str = "baseline", seed: int = 0,
                 probing: bool | None = None) -> None:
        spec = method_spec(method)
        self.scenario = scenario
        self.method = method
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        cfg = scenario.controller
        boxes = [BoxSpec(o.name, o.position, o.yaw, o.size, o.mass_kg, o.friction)
                 for o in scenario.obstacles]
        self.scene: Scene = build_scene(boxes, timestep=1.0 / cfg.rates.pd_hz)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = self.scene.home_qpos(scenario.start, scenario.start_yaw)
        mujoco.mj_forward(self.model, self.data)
        safe_method = spec.safety
        # The safety methods learn the masses first: they always probe the boxes.
        if probing is None:
            probing = cfg.probe.enabled or spec.probes
        probing = probing and bool(scenario.obstacles)
        probe = ProbePlanner(cfg.probe, heading=scenario.start_yaw) if probing else None
        radii = [footprint_radius(o.size[:2]) for o in scenario.obstacles]
        nav = cfg.navigation
        safety = (SafetyPlanner(cfg.safety, radii, nav.speed_max, nav.kp,
                                velocity_box=(nav.backward_speed_max, nav.speed_max,
                                              nav.lateral_speed_max),
                                heading=scenario.start_yaw,
                                fixed_order=[[o.name for o in scenario.obstacles].index(name)
                                             for name in cfg.safety.priority])
                  if safe_method and scenario.obstacles else None)
        self.box_observer = BoxObserver(self.model, self.scene.box_bodies, scenario.perception,
                                        np.random.default_rng([seed, 1]))
        self._box_sizes = np.array([o.size[:2] for o in scenario.obstacles]).reshape(-1, 2)
        # r_i² + ζ_i of each box's barrier on the true pelvis, the margin covering the robot's
        # reach at box height (no tracking term): h_i ≥ 0 means the robot cannot touch box i.
        self._barrier_threshold = [r * r + margin_for_extent(r, cfg.safety.extent)
                                   for r in radii]
        self.controller = WalkingController(
            self.scene, cfg, np.asarray(scenario.goal), heading=scenario.start_yaw,
            probe=probe, box_observer=self._box_view if probe or safety else None,
            box_frictions=[o.friction for o in scenario.obstacles], safety=safety,
            dob=spec.dob)
        names = [o.name for o in scenario.obstacles]
        self.metrics = EpisodeMetrics(**{key: dict.fromkeys(names, math.inf) for key in (
            "min_h", "min_h_probing", "min_h_planner", "min_clearance",
            "min_clearance_probing")})
        # Ground truth of the robot's reach into each box's circumscribed cylinder (metrics).
        self._capsules = capsule_geoms(self.model, self.scene.index.robot_geoms)
        self._box_radii = radii
        self._box_heights = [o.size[2] for o in scenario.obstacles]
        self._foot_geoms = set(self.scene.index.foot_geoms.tolist())
        self._robot_geoms = set(self.scene.index.robot_geoms.tolist())
        self._floor = self.model.geom("floor").id
        self._robot_geom_list = self.scene.index.robot_geoms.tolist()
        self._box_geoms = box_geoms(self.model, self.scene.box_bodies)
        # (box, true force, f_cm, f_imp, paper blend, inverse dynamics), forces on the box [N].
        self.force_samples: list[tuple[int, ...]] = []
        self._last_step_count = 0
        self._last_plan = None
        # Called with the data after every step (kinematics computed), e.g. a video recorder.
        self.on_step: Callable[[mujoco.MjData], None] | None = None
        self.log: dict[str, list] = {k: [] for k in (
            "t", "pelvis", "yaw", "com", "stance", "desired_velocity", "torque", "push",
            "boxes", "probe_box", "h", "clearance", "planner", "h_planner", "filter_status",
            "slack", "priority", "dob_correction", "dob_estimate")}

    def _box_view(self, data: mujoco.MjData) -> BoxView:
        """Perceived boxes (with the scenario's sensor noise) and their footprint geometry.

        The geometry (size) is what a camera sees; masses and contact forces are never passed.
        """
        seen = self.box_observer.observe(data)
        rel = seen.yaw - self.scenario.start_yaw
        sizes = self._box_sizes
        half = 0.5 * (np.abs(np.cos(rel)) * sizes[:, 0] + np.abs(np.sin(rel)) * sizes[:, 1])
        return BoxView(np.asarray(seen.position), np.asarray(seen.linear_velocity), half,
                       0.5 * sizes)

    def _push_force(self, t: float) -> np.ndarray:
        force = np.zeros(3)
        for push in self.scenario.pushes:
            if push.start_s <= t < push.start_s + push.duration_s:
                force += push.force_n
        return force

    def _fall_reason(self) -> str:
        """Why the robot counts as fallen, or "" if it does not."""
        if self.data.qpos[2] < FALL_HEIGHT:
            return f"pelvis height {self.data.qpos[2]:.3f} m below {FALL_HEIGHT} m"
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            other = c.geom2 if c.geom1 == self._floor else c.geom1 if c.geom2 == self._floor else -1
            if other in self._robot_geoms and other not in self._foot_geoms:
                body = self.model.body(self.model.geom_bodyid[other]).name
                name = self.model.geom(other).name
                what = f"geom '{name}'" if name else f"geom {other}"
                return f"robot {what} of body '{body}' touched the floor"
        return ""

    def run(self, progress: bool = False) -> dict[str, Any]:
        """Simulate to the end or to a terminal event; return the summary dict."""
        m, d, ctrl = self.model, self.data, self.controller
        scenario = self.scenario
        n_ticks = round(scenario.duration_s / m.opt.timestep)
        log_every = max(1, round(1.0 / (LOG_RATE_HZ * m.opt.timestep)))
        pelvis = self.scene.index.pelvis_body
        goal = np.asarray(scenario.goal)
        tolerance = scenario.controller.navigation.goal_tolerance
        stop_after = scenario.stop_after_goal_s
        bar = None
        if progress:
            from tqdm import tqdm
            # disable=None: no bar when stderr is not a terminal (logs, CI, pipes).
            bar = tqdm(total=round(scenario.duration_s, 2), unit="sim s", leave=False,
                       disable=None,
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
        status, reason, fault = "timeout", "", None
        checked = float(d.time)  # time of the last check that found the state valid [s]
        wall_start = time.perf_counter()
        # MuJoCo's own warnings go to the log, not to stdout and MUJOCO_LOG.TXT in the cwd.
        previous_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda text: _LOG.warning("MuJoCo: %s", text.strip()))
        mujoco.mj_step1(m, d)
        ctrl.reset(d)
        on_step = self.on_step
        try:
            for tick in range(n_ticks):
                push = self._push_force(d.time)
                d.xfrc_applied[pelvis, :3] = push
                ctrl.step(d)
                mujoco.mj_step2(m, d)
                self._account(tick, push, goal, tolerance, log_every)
                reached = self.metrics.reached_time
                if stop_after is not None and reached is not None and (
                        d.time >= reached + stop_after):
                    break
                if tick % CHECK_EVERY == 0:
                    reason = self._divergence()
                    if reason:
                        status = "diverged"
                        # After a MuJoCo reset d.time restarted: report the last good check.
                        fault = {"layer": "physics", "time_s": max(float(d.time), checked),
                                 "message": reason}
                        break
                    reason = self._fall_reason()
                    if reason:
                        status = "fell"
                        break
                    checked = float(d.time)
                mujoco.mj_step1(m, d)
                if on_step is not None:
                    # After mj_step1, so xpos/xmat match the new qpos (what a renderer draws).
                    on_step(d)
                if bar is not None and tick % 2000 == 0:
                    bar.n = round(d.time, 2)
                    bar.refresh()
        except ControlFault as err:
            status = "diverged"
            fault = {"layer": err.layer, "time_s": float(d.time), "message": err.message}
        finally:
            mujoco.set_mju_user_warning(previous_handler)
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - wall_start
        if status == "timeout" and self.metrics.reached_time is not None:
            status = "reached"
        summary = self._summary(status, wall)
        summary["status_detail"] = self._status_detail(status, reason, fault, summary)
        summary["fault"] = fault
        summary["warnings"] = self._warnings()
        if status in ("fell", "diverged"):
            _LOG.warning("%s", summary["status_detail"])
        for warning in summary["warnings"]:
            _LOG.warning("%s", warning)
        return summary

    def _divergence(self) -> str:
        """Why the simulation state is invalid, or "" if it is not."""
        d = self.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return "non-finite simulation state"
        speed = float(np.max(np.abs(d.qvel)))
        if speed > DIVERGED_SPEED:
            return f"generalised velocity {speed:.3g} beyond {DIVERGED_SPEED:g}"
        for warning, what in _BAD_STATE_WARNINGS.items():
            if d.warning[warning].number > 0:
                return f"MuJoCo warning: {what}"
        return ""

    def _status_detail(self, status: str, reason: str, fault: dict[str, Any] | None,
                       summary: dict[str, Any]) -> str:
        """One line saying why the run ended."""
        t = float(self.data.time)
        if status == "diverged" and fault is not None:
            return f"diverged at {fault['time_s']:.3f} s in {fault['layer']}: {fault['message']}"
        if status == "fell":
            return f"fell at {t:.3f} s: {reason}"
        if status == "reached":
            return (f"reached the goal at {summary['time_to_goal_s']:.2f} s; final error "
                    f"{summary['goal_error_m']:.3f} m at {t:.2f} s")
        return (f"ran {t:.2f} s without reaching the goal (final error "
                f"{summary['goal_error_m']:.3f} m)")

    def _warnings(self) -> list[str]:
        """What degraded the run without ending it, one line each."""
        out = []
        metrics, ctrl = self.metrics, self.controller
        fallbacks = metrics.filter_status.get("fallback", 0)
        if fallbacks:
            total = sum(metrics.filter_status.values())
            out.append(f"safety filter: brake fallback on {fallbacks} of {total} planner ticks, "
                       f"first at {metrics.first_fallback_s:.3f} s")
        estimator = ctrl.estimator
        if estimator is not None:
            if estimator.dropped_samples:
                out.append(f"estimation: {estimator.dropped_samples} non-finite force samples "
                           "dropped")
            for i, estimate in sorted(estimator.estimates.items()):
                if estimate.best.n_samples == 0 and not estimate.best.known:
                    out.append(f"estimation: no contact samples for box "
                               f"'{self.scene.box_names[i]}'; its mass is unknown (it ranks "
                               "by the unknown-first rule)")
        return out

    def _account(self, tick: int, push: np.ndarray, goal: np.ndarray, tolerance: float,
                 log_every: int) -> None:
        d, ctrl, metrics = self.data, self.controller, self.metrics
        metrics.ticks += 1
        metrics.saturated_ticks += ctrl.saturated
        np.maximum(metrics.max_torque, np.abs(ctrl.tau), out=metrics.max_torque)
        pelvis_xy = d.qpos[0:2]
        if metrics.reached_time is None and np.linalg.norm(pelvis_xy - goal) <= tolerance:
            metrics.reached_time = float(d.time)
        observers = ctrl.observers
        if observers is not None:
            np.maximum(metrics.max_dob_correction, np.abs(ctrl.dob_correction),
                       out=metrics.max_dob_correction)
        if ctrl.gait.step_count != self._last_step_count:
            self._last_step_count = ctrl.gait.step_count
            metrics.step_lengths_x.append(float(ctrl.gait.last_step[0]))
            if observers is not None:
                np.maximum(metrics.max_dob_estimate,
                           np.abs([o.matched_estimate for o in observers]),
                           out=metrics.max_dob_estimate)
        # Probing touches the boxes on purpose: its barrier values are kept apart from those
        # of the navigation phase, which the safety filter is responsible for.
        probing = ctrl.probe is not None and not ctrl.probe.done
        min_h = metrics.min_h_probing if probing else metrics.min_h
        for name, body, threshold in zip(self.scene.box_names, self.scene.box_bodies,
                                         self._barrier_threshold, strict=True):
            # The barrier at the true pelvis and the box's true centre [m²].
            h = float(np.sum((pelvis_xy - d.xpos[body][:2]) ** 2) - threshold)
            min_h[name] = min(min_h[name], h)
        plan = ctrl.safety_step
        if plan is not None and plan is not self._last_plan:
            self._last_plan = plan
            for name, h in zip(self.scene.box_names, plan.h.tolist(), strict=True):
                metrics.min_h_planner[name] = min(metrics.min_h_planner[name], h)
            status = plan.result.status
            metrics.filter_status[status] = metrics.filter_status.get(status, 0) + 1
            if status == "fallback" and metrics.first_fallback_s is None:
                metrics.first_fallback_s = float(d.time)
            metrics.max_slack = max(metrics.max_slack, *plan.result.slack, 0.0)
        estimator = ctrl.estimator
        if estimator is not None and tick % ctrl.planner_every == 0 and estimator.in_contact.any():
            # Ground truth for the force estimate (metrics only): MuJoCo's contact forces of
            # the robot on the box in contact, read after the completed step.
            true = robot_box_forces(self.model, d, self._robot_geom_list, self._box_geoms)
            box = int(np.argmax(estimator.in_contact))
            self.force_samples.append((box, true[box].copy(), estimator.force_cm.copy(),
                                       estimator.force_imp.copy(), estimator.force_paper.copy(),
                                       estimator.force_id.copy()))
        if tick % log_every == 0:
            yaw = quat_yaw(d.qpos[3:7])
            metrics.yaw_errors.append(_wrap(yaw - ctrl.heading))
            log = self.log
            log["t"].append(d.time)
            log["pelvis"].append(d.qpos[0:3].copy())
            log["yaw"].append(yaw)
            log["com"].append(ctrl.kin.com.copy())
            log["stance"].append(ctrl.gait.stance if ctrl.gait.mode == "walk" else -1)
            log["desired_velocity"].append(ctrl.desired_velocity.copy())
            log["torque"].append(ctrl.tau.copy())
            log["push"].append(push.copy())
            log["boxes"].append(np.array([d.xpos[b] for b in self.scene.box_bodies]).reshape(-1))
            target = ctrl.probe_target
            log["probe_box"].append(-1 if target is None or target.box is None else target.box)
            boxes_xy = np.array([d.xpos[b][:2] for b in self.scene.box_bodies]).reshape(-1, 2)
            clearance = [disk_clearance(self.model, d, self._capsules, boxes_xy[i],
                                        self._box_radii[i], self._box_heights[i])
                         for i in range(len(boxes_xy))]
            log["clearance"].append(np.asarray(clearance))
            worst = metrics.min_clearance_probing if probing else metrics.min_clearance
            for name, c in zip(self.scene.box_names, clearance, strict=True):
                worst[name] = min(worst[name], c)
            log["h"].append(np.sum((boxes_xy - pelvis_xy) ** 2, axis=1)
                            - np.asarray(self._barrier_threshold))
            n_box = len(self.scene.box_bodies)
            if plan is None:
                log["planner"].append(np.full(4, np.nan))
                log["h_planner"].append(np.full(n_box, np.nan))
                log["filter_status"].append(-1)
                log["slack"].append(np.full(2, np.nan))
            else:
                log["planner"].append(np.concatenate((plan.position, plan.velocity)))
                log["h_planner"].append(plan.h.copy())
                log["filter_status"].append(FILTER_STATUS_CODES[plan.result.status])
                slack = np.full(2, np.nan)
                slack[:min(2, len(plan.result.slack))] = plan.result.slack[:2]
                log["slack"].append(slack)
            order = ctrl.estimator.order if ctrl.estimator is not None else ()
            log["priority"].append(np.array(
                list(order) + [-1] * (n_box - len(order)), dtype=int)[:n_box])
            # The correction added to the current step and the step-equivalent estimate d̂ per
            # plane (sagittal, lateral) [m]; NaN without observers.
            if observers is None:
                log["dob_correction"].append(np.full(2, np.nan))
                log["dob_estimate"].append(np.full(2, np.nan))
            else:
                log["dob_correction"].append(ctrl.dob_correction.copy())
                log["dob_estimate"].append(np.array([o.matched_estimate for o in observers]))

    def _summary(self, status: str, wall: float) -> dict[str, Any]:
        d, metrics, scenario = self.data, self.metrics, self.scenario
        goal_error = float(np.linalg.norm(d.qpos[0:2] - np.asarray(scenario.goal)))
        yaw_errors = np.abs(np.asarray(metrics.yaw_errors)) if metrics.yaw_errors else np.zeros(1)
        displacement = {
            name: float(np.linalg.norm(d.xpos[body][:2] - np.asarray(o.position)))
            for name, body, o in zip(self.scene.box_names, self.scene.box_bodies,
                                     scenario.obstacles, strict=True)
        }
        return {
            "scenario": scenario.name,
            "method": self.method,
            "seed": self.seed,
            "status": status,
            "reached_goal": status == "reached",
            "fell": status == "fell",
            "goal_error_m": goal_error,
            "distance_walked_m": float(np.linalg.norm(d.qpos[0:2] - np.asarray(scenario.start))),
            "time_to_goal_s": metrics.reached_time,
            "sim_time_s": float(d.time),
            "wall_time_s": wall,
            "real_time_factor": float(d.time) / wall if wall > 0 else None,
            "max_step_length_x_m": max((abs(s) for s in metrics.step_lengths_x), default=0.0),
            "n_steps": len(metrics.step_lengths_x),
            "yaw_error_max_rad": float(yaw_errors.max()),
            "yaw_error_rms_rad": float(np.sqrt(np.mean(yaw_errors ** 2))),
            "min_h": _finite(metrics.min_h),
            "min_h_probing": _finite(metrics.min_h_probing),
            "min_h_planner": _finite(metrics.min_h_planner),
            "min_clearance_m": _finite(metrics.min_clearance),
            "min_clearance_probing_m": _finite(metrics.min_clearance_probing),
            "barrier_margins_m2": self._barrier_margins(),
            "safety_filter": (scenario.controller.safety.filter
                              if self.controller.safety is not None else None),
            "filter_status_counts": dict(sorted(metrics.filter_status.items())),
            "max_filter_slack": metrics.max_slack,
            "priority": self._priority_names(),
            "dob": self._dob_summary(),
            "mass_estimates_kg": self._mass_estimates(),
            "mass_estimates_by_method": self._mass_estimates_by_method(),
            "force_estimate": self._force_quality(),
            "probe_done_time_s": self.controller.probe_done_time,
            "true_masses_kg": {o.name: o.mass_kg for o in scenario.obstacles},
            "obstacle_displacement_m": displacement,
            "saturation_fraction": metrics.saturated_ticks / max(metrics.ticks, 1),
            "max_joint_torque_nm": float(metrics.max_torque.max()),
            "max_joint_torque_per_motor_nm": metrics.max_torque.round(2).tolist(),
            "pushes": [{"start_s": p.start_s, "duration_s": p.duration_s,
                        "force_n": list(p.force_n)} for p in scenario.pushes],
            "rates_hz": {"pd": scenario.controller.rates.pd_hz,
                         "planner": scenario.controller.rates.planner_hz},
            "versions": {"safewalk": safewalk.__version__, "mujoco": mujoco.__version__,
                         "python": platform.python_version(), "numpy": np.__version__},
        }

    def _barrier_margins(self) -> dict[str, dict[str, float]]:
        """ζ_i of each box for the true-pelvis barrier (min_h) and for the planner [m²]."""
        safety = self.controller.safety
        out = {}
        for i, (name, r) in enumerate(zip(self.scene.box_names, self._box_radii, strict=True)):
            out[name] = {"radius_m": r, "zeta_robot": self._barrier_threshold[i] - r * r}
            if safety is not None:
                out[name]["zeta_planner"] = safety.margins[i]
        return out

    def _dob_summary(self) -> dict[str, Any] | None:
        """The observers' parameters and largest |correction|, |d̂| per plane [m]; None if off."""
        if self.controller.observers is None:
            return None
        cfg = self.scenario.controller.dob
        metrics = self.metrics
        return {"kind": cfg.kind, "cutoff_hz": cfg.cutoff_hz, "order": cfg.order,
                "hold": cfg.hold, "step_input": cfg.step_input,
                "max_abs_correction_m": dict(zip(DOB_PLANES, metrics.max_dob_correction.tolist(),
                                                 strict=True)),
                "max_abs_estimate_m": dict(zip(DOB_PLANES, metrics.max_dob_estimate.tolist(),
                                               strict=True))}

    def _priority_names(self) -> list[str]:
        est = self.controller.estimator
        if est is None:
            return []
        return [self.scene.box_names[i] for i in est.order]

    def _mass_estimates(self) -> dict[str, float | None]:
        est = self.controller.estimator
        out: dict[str, float | None] = {name: None for name in self.scene.box_names}
        if est is not None:
            for i, e in est.estimates.items():
                out[self.scene.box_names[i]] = e.best.mass_kg
        return out

    def _mass_estimates_by_method(self) -> dict[str, dict[str, Any]]:
        est = self.controller.estimator
        if est is None:
            return {}
        return {self.scene.box_names[i]: {
            method: {"mass_kg": m.mass_kg, "std_kg": m.std_kg, "n_samples": m.n_samples,
                     "lower_bound_kg": m.lower_bound_kg}
            for method, m in e.by_method.items()} for i, e in est.estimates.items()}

    def _force_quality(self) -> dict[str, Any]:
        """Estimated vs true horizontal force on the touched box over the contact samples.

        For the paper's parts f_cm and f_imp, their blend, and the inverse-dynamics estimate:
        mean absolute error of the horizontal force and the correlation of each horizontal
        component with MuJoCo's contact force, over the samples the controller flagged as
        contact with the probed box.
        """
        if not self.force_samples:
            return {"n_samples": 0}
        true = np.array([s[1][:2] for s in self.force_samples])
        out: dict[str, Any] = {"n_samples": len(self.force_samples),
                               "mean_true_n": true.mean(axis=0).tolist()}
        for name, column in (("centroidal", 2), ("impedance", 3), ("paper_blend", 4),
                             ("inverse_dynamics", 5)):
            est = np.array([s[column][:2] for s in self.force_samples])
            corr = [float(np.corrcoef(est[:, k], true[:, k])[0, 1])
                    if np.std(true[:, k]) > 0 and np.std(est[:, k]) > 0 else None
                    for k in range(2)]
            out[name] = {"mae_n": float(np.linalg.norm(est - true, axis=1).mean()),
                         "correlation_xy": corr, "mean_est_n": est.mean(axis=0).tolist()}
        # The blend weight γ of the paper's estimate that fits this run best (grid search on
        # the mean absolute error), so γ can be chosen from data rather than guessed.
        f_cm = np.array([s[2][:2] for s in self.force_samples])
        f_imp = np.array([s[3][:2] for s in self.force_samples])
        grid = np.linspace(0.0, 1.0, 21)
        maes = [float(np.linalg.norm(g * f_cm + (1 - g) * f_imp - true, axis=1).mean())
                for g in grid]
        out["best_gamma"] = float(grid[int(np.argmin(maes))])
        out["best_gamma_mae_n"] = min(maes)
        return out

    def write_log(self, path: pathlib.Path) -> None:
        """Write the time-series log as ``.npz`` (atomically)."""
        arrays = {k: np.asarray(v) for k, v in self.log.items()}
        arrays["box_names"] = np.asarray(self.scene.box_names, dtype=str)
        atomic_write_npz(path, **arrays)


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    """JSON-safe per-obstacle minima: None where nothing was recorded (still +inf)."""
    return {k: (v if math.isfinite(v) else None) for k, v in values.items()}


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def run_episode(scenario: Scenario, method: str = "baseline", seed: int = 0,
                out_dir: pathlib.Path | None = None, video: bool = False,
                progress: bool = False) -> dict[str, Any]:
    """Run one episode and write ``summary.json`` and ``log.npz`` into ``out_dir``.

    Args:
        scenario: Validated scenario.
        method: ``baseline``, ``cbf`` or ``cbf-dob``.
        seed: Random seed.
        out_dir: Output folder (created); nothing is written when None.
        video: Also render ``video.mp4`` (pelvis-tracking camera, 30 fps of simulated time);
            needs ``out_dir`` and an OpenGL backend (``MUJOCO_GL=egl`` without a display).
        progress: Show a progress bar.

    Returns:
        The summary dict (also written as ``summary.json``).

    Raises:
        ValueError: ``video`` without ``out_dir``.
        safewalk.analysis.render.RenderError: ``video`` but no OpenGL backend is usable.
    """
    if video and out_dir is None:
        raise ValueError("video needs out_dir: the video is written to out_dir/video.mp4")
    episode = Episode(scenario, method, seed)
    with contextlib.ExitStack() as resources:
        recorder = None
        if video:
            from safewalk.analysis.render import VideoRecorder

            # Opened before the run, so a missing OpenGL backend fails before minutes of work.
            recorder = resources.enter_context(VideoRecorder(episode.model))
            episode.on_step = recorder.maybe_capture
        summary = episode.run(progress=progress)
        if out_dir is not None:
            write_result(pathlib.Path(out_dir), summary, episode, recorder)
    return summary


def write_result(out_dir: pathlib.Path, summary: dict[str, Any], episode: Episode,
                 recorder: Any = None,
                 arrays: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> None:
    """Write an episode's result into ``out_dir`` as one set: ``summary.json`` marks it complete.

    Each file is atomic (`safewalk.io`). Across files: temporary files a killed earlier writer
    left are removed, an older ``summary.json`` is removed first and the new one written last,
    so a directory holding a ``summary.json`` always has the log (and video, and extra arrays)
    of that same run, whenever the process dies.

    Args:
        out_dir: Output folder (created).
        summary: The episode's summary.
        episode: The finished episode (its log).
        recorder: A `VideoRecorder` whose frames go to ``video.mp4``, or None.
        arrays: Further ``.npz`` files of the run, file name → arrays by name.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_partial_files(out_dir)
    (out_dir / "summary.json").unlink(missing_ok=True)
    episode.write_log(out_dir / "log.npz")
    for name, content in (arrays or {}).items():
        atomic_write_npz(out_dir / name, **content)
    if recorder is not None:
        recorder.write(out_dir / "video.mp4")
    atomic_write_json(out_dir / "summary.json", summary)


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
    from dataclasses import replace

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
