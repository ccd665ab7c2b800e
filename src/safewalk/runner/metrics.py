"""Per-step accounting of an episode: running metrics and the time-series log.

After every simulation step the runner hands this module the controller's torques and its latest
`TickRecord`, and the ground truth of the simulation (``safewalk.world.truth``): MuJoCo's
contact forces and the robot's true geometry are read here for metrics only; the controller
never sees them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from safewalk.control.record import TickRecord
from safewalk.geometry import quat_yaw, wrap_angle
from safewalk.world.scene import Scene
from safewalk.world.truth import box_geoms, capsule_geoms, disk_clearance, robot_box_forces

LOG_RATE_HZ = 100.0
"""Rate of the time-series log [Hz]."""
FILTER_STATUS_CODES = {"ok": 0, "relaxed": 1, "fallback": 2}
"""Codes of the safety filter's status in the log (−1: no planner tick yet)."""
LOG_KEYS = ("t", "pelvis", "yaw", "com", "stance", "desired_velocity", "torque", "push",
            "boxes", "probe_box", "h", "clearance", "planner", "h_planner", "filter_status",
            "slack", "priority", "dob_correction", "dob_estimate")
"""The series of ``log.npz``, one row per log tick."""


@dataclass
class EpisodeMetrics:
    """Running metrics of one episode (what ``summary.json`` reports).

    Per box name: ``min_h`` (barrier at the true pelvis after probing), ``min_h_probing``
    (during probing, when touching the boxes is the point), ``min_h_planner`` (at the safety
    planner's state), ``min_clearance`` and ``min_clearance_probing`` (the robot's true gap to
    each box's circumscribed cylinder).
    """

    nu: int
    box_names: tuple[str, ...]
    ticks: int = 0
    saturated_ticks: int = 0
    max_torque: NDArray[np.float64] = field(init=False)
    reached_time: float | None = None
    yaw_errors: list[float] = field(default_factory=list)
    step_lengths_x: list[float] = field(default_factory=list)
    footsteps: list[tuple[float, float, float, float]] = field(default_factory=list)
    min_h: dict[str, float] = field(init=False)
    min_h_probing: dict[str, float] = field(init=False)
    min_h_planner: dict[str, float] = field(init=False)
    min_clearance: dict[str, float] = field(init=False)
    min_clearance_probing: dict[str, float] = field(init=False)
    filter_status: dict[str, int] = field(default_factory=dict)
    first_fallback_s: float | None = None
    max_slack: float = 0.0
    max_dob_correction: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    max_dob_estimate: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        self.max_torque = np.zeros(self.nu)
        for key in ("min_h", "min_h_probing", "min_h_planner", "min_clearance",
                    "min_clearance_probing"):
            setattr(self, key, dict.fromkeys(self.box_names, math.inf))


class EpisodeAccount:
    """Accumulates the metrics, the force samples and the log of one episode.

    Args:
        scene: The episode's scene.
        data: Its simulation state.
        goal: Goal x, y [m].
        goal_tolerance: Distance at which the goal counts as reached [m].
        barrier_thresholds: r_i² + ζ_i of each box's barrier on the true pelvis [m²].
        box_radii: Circumscribed footprint radius of each box [m].
        box_heights: Height of each box [m].
        log_every: Simulation steps per log row.
    """

    def __init__(self, scene: Scene, data: mujoco.MjData, goal: NDArray[np.float64],
                 goal_tolerance: float, barrier_thresholds: list[float],
                 box_radii: list[float], box_heights: list[float], log_every: int) -> None:
        self.scene = scene
        self.data = data
        self.goal = goal
        self.goal_tolerance = goal_tolerance
        self.barrier_thresholds = barrier_thresholds
        self.box_radii = box_radii
        self.box_heights = box_heights
        self.log_every = log_every
        model, layout = scene.model, scene.layout
        self.metrics = EpisodeMetrics(model.nu, scene.box_names)
        # (box, true force, f_cm, f_imp, paper blend, inverse dynamics): forces on the box [N].
        self.force_samples: list[tuple] = []
        self.log: dict[str, list] = {key: [] for key in LOG_KEYS}
        self._capsules = capsule_geoms(model, layout.robot_geoms)
        self._robot_geoms = layout.robot_geoms.tolist()
        self._box_geoms = box_geoms(model, scene.box_bodies)
        self._record: TickRecord | None = None
        self._plan = None
        self._step_count = 0

    def update(self, tick: int, record: TickRecord, tau: NDArray[np.float64], saturated: bool,
               push: NDArray[np.float64]) -> None:
        """Account for the simulation step ``tick`` that just completed.

        Args:
            tick: Index of the step.
            record: The controller's latest control-tick record.
            tau: Joint torques applied in the step [N·m].
            saturated: Whether a motor command was clipped in the step.
            push: External force on the pelvis in the step, world (3,) [N].
        """
        d, metrics, scene = self.data, self.metrics, self.scene
        metrics.ticks += 1
        metrics.saturated_ticks += saturated
        np.maximum(metrics.max_torque, np.abs(tau), out=metrics.max_torque)
        pelvis_xy = d.qpos[0:2]
        if metrics.reached_time is None and np.linalg.norm(pelvis_xy - self.goal) <= (
                self.goal_tolerance):
            metrics.reached_time = float(d.time)
        new_tick = record is not self._record
        self._record = record
        observed = record.dob_estimate is not None
        if observed and record.step is not None:
            np.maximum(metrics.max_dob_correction, np.abs(record.step.correction),
                       out=metrics.max_dob_correction)
        gait = record.gait
        if gait.step_count != self._step_count:
            self._step_count = gait.step_count
            metrics.step_lengths_x.append(float(gait.last_step[0]))
            metrics.footsteps.append((float(d.time), float(gait.last_step[0]),
                                      float(gait.last_pivot[0]), float(gait.last_pivot[1])))
            if observed:
                np.maximum(metrics.max_dob_estimate, np.abs(record.dob_estimate),
                           out=metrics.max_dob_estimate)
        # Probing touches the boxes on purpose: its barrier values are kept apart from those
        # of the navigation phase, which the safety filter is responsible for.
        probing = record.probing
        min_h = metrics.min_h_probing if probing else metrics.min_h
        for name, body, threshold in zip(scene.box_names, scene.box_bodies,
                                         self.barrier_thresholds, strict=True):
            # The barrier at the true pelvis and the box's true centre [m²].
            h = float(np.sum((pelvis_xy - d.xpos[body][:2]) ** 2) - threshold)
            min_h[name] = min(min_h[name], h)
        plan = record.command.safety
        if plan is not None and plan is not self._plan:
            self._plan = plan
            for name, h in zip(scene.box_names, plan.h.tolist(), strict=True):
                metrics.min_h_planner[name] = min(metrics.min_h_planner[name], h)
            status = plan.result.status
            metrics.filter_status[status] = metrics.filter_status.get(status, 0) + 1
            if status == "fallback" and metrics.first_fallback_s is None:
                metrics.first_fallback_s = float(d.time)
            metrics.max_slack = max(metrics.max_slack, *plan.result.slack, 0.0)
        interaction = record.interaction
        if new_tick and interaction is not None and interaction.in_contact.any():
            # Ground truth for the force estimate (metrics only): MuJoCo's contact forces of
            # the robot on the box in contact, read after the completed step.
            true = robot_box_forces(scene.model, d, self._robot_geoms, self._box_geoms)
            box = int(np.argmax(interaction.in_contact))
            self.force_samples.append((box, true[box].copy(), interaction.force_cm.copy(),
                                       interaction.force_imp.copy(),
                                       interaction.force_paper.copy(),
                                       interaction.force_id.copy()))
        if tick % self.log_every == 0:
            self._log(record, tau, push, probing)

    def _log(self, record: TickRecord, tau: NDArray[np.float64], push: NDArray[np.float64],
             probing: bool) -> None:
        d, metrics, scene, log = self.data, self.metrics, self.scene, self.log
        yaw = quat_yaw(d.qpos[3:7])
        metrics.yaw_errors.append(wrap_angle(yaw - record.heading))
        log["t"].append(d.time)
        log["pelvis"].append(d.qpos[0:3].copy())
        log["yaw"].append(yaw)
        log["com"].append(record.com)
        log["stance"].append(record.gait.stance if record.gait.mode == "walk" else -1)
        log["desired_velocity"].append(record.command.velocity.copy())
        log["torque"].append(tau.copy())
        log["push"].append(push.copy())
        log["boxes"].append(np.array([d.xpos[b] for b in scene.box_bodies]).reshape(-1))
        probe = record.command.probe
        log["probe_box"].append(-1 if probe is None or probe.box is None else probe.box)
        boxes_xy = np.array([d.xpos[b][:2] for b in scene.box_bodies]).reshape(-1, 2)
        clearance = [disk_clearance(scene.model, d, self._capsules, boxes_xy[i],
                                    self.box_radii[i], self.box_heights[i])
                     for i in range(len(boxes_xy))]
        log["clearance"].append(np.asarray(clearance))
        worst = metrics.min_clearance_probing if probing else metrics.min_clearance
        for name, c in zip(scene.box_names, clearance, strict=True):
            worst[name] = min(worst[name], c)
        log["h"].append(np.sum((boxes_xy - d.qpos[0:2]) ** 2, axis=1)
                        - np.asarray(self.barrier_thresholds))
        n_box = len(scene.box_bodies)
        plan = record.command.safety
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
        order = record.interaction.order if record.interaction is not None else ()
        log["priority"].append(np.array(
            list(order) + [-1] * (n_box - len(order)), dtype=int)[:n_box])
        # The correction added to the current step and the step-equivalent estimate d̂ per
        # plane (sagittal, lateral) [m]; NaN without observers.
        if record.dob_estimate is None:
            log["dob_correction"].append(np.full(2, np.nan))
            log["dob_estimate"].append(np.full(2, np.nan))
        else:
            correction = record.step.correction if record.step is not None else (0.0, 0.0)
            log["dob_correction"].append(np.array(correction))
            log["dob_estimate"].append(np.array(record.dob_estimate))
