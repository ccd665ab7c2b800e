"""Per-tick accounting of an episode: running metrics and the time-series log.

After every control tick (its last simulation step) the runner hands this module the torques
of that step and the controller's latest `TickRecord`, and the ground truth of the simulation
(``safewalk.world.truth``): MuJoCo's contact forces and the robot's true geometry are read here
for metrics only; the controller never sees them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from safewalk.control.record import TickRecord
from safewalk.geometry import quat_yaw, wrap_angle
from safewalk.kernel_types import F1, F2, I1, I8
from safewalk.safety.cbf import SegmentBarrier
from safewalk.safety.planner import PlannerStep
from safewalk.world.contacts import ContactLedger
from safewalk.world.scene import Scene
from safewalk.world.truth import (
    ContactForceReader,
    box_geoms,
    capsule_geoms,
    disk_clearances_nb,
    wall_clearances,
)

LOG_RATE_HZ = 100.0
"""Rate of the time-series log [Hz]."""
FILTER_STATUS_CODES = {"ok": 0, "relaxed": 1, "fallback": 2}
"""Codes of the safety filter's status in the log (−1: no planner tick yet)."""
LOG_KEYS = ("t", "pelvis", "yaw", "com", "stance", "desired_velocity", "torque", "push",
            "boxes", "probe_box", "h", "clearance", "planner", "h_planner", "filter_status",
            "slack", "priority", "dob_correction", "dob_estimate")
"""The series of ``log.npz``, one row per log tick."""
TRACKING_NEAR_M = 0.05
"""How near its keep-out circle the safety planner's state must be for a tracking-lag sample
[m]: there the barrier constrains the plan, and a lag beyond the tracking margin breaks the
true barrier."""
_NAVIGATION, _PROBING = 0, 1
"""Rows of `EpisodeMetrics.true_min_h`."""
# Relative slack of the scalar pre-test of the goal distance: far above the few ulps by which
# it can differ from the exact test.
_GOAL_SLACK = 1e-9


def _keep_max_abs(maxima: list[float], values: tuple[float, float]) -> None:
    """``maxima ← max(maxima, |values|)`` for two planes, a NaN sticking as in ``np.maximum``.

    Scalar arithmetic on Python floats: runs every tick, where numpy's per-element indexing
    costs more than the math.
    """
    for k in range(2):
        magnitude = abs(values[k])
        if magnitude > maxima[k] or magnitude != magnitude:
            maxima[k] = magnitude


@numba.njit((F1, F1, F1, F2, I1, F1, F1, F2, I8, F1), cache=True)
def step_metrics_nb(tau: NDArray[np.float64], max_torque: NDArray[np.float64],
                    qpos: NDArray[np.float64], xpos: NDArray[np.float64],
                    box_bodies: NDArray[np.intp], thresholds: NDArray[np.float64],
                    h: NDArray[np.float64], min_h: NDArray[np.float64], row: int,
                    goal: NDArray[np.float64]) -> float:
    """The metrics of one simulation step that change every step, updated in place.

    ``max_torque ← max(max_torque, |τ|)`` (NaN propagates, as in ``np.maximum``) and, per box
    i, the barrier at the true pelvis ``h_i = ‖p − c_i‖² − (r_i² + ζ_i)``, p the pelvis x, y
    (``qpos[0:2]``) and c_i the box centre (``xpos``) [m²], and its running minimum
    ``min_h[row, i] ← min(min_h[row, i], h_i)``.

    Args:
        tau: Joint torques of the step (nu,) [N·m].
        max_torque: Running maxima of |τ| (nu,) [N·m], updated.
        qpos: The simulation's ``qpos``; the pelvis is its first two entries [m].
        xpos: The simulation's ``xpos`` (nbody, 3) [m].
        box_bodies: Body ids of the boxes (n,).
        thresholds: r_i² + ζ_i of each box (n,) [m²].
        h: The barrier of each box (n,) [m²], written.
        min_h: Running minima of the barrier (2, n) [m²], row ``row`` updated.
        row: The row to update (`_NAVIGATION` or `_PROBING`).
        goal: Goal x, y (2,) [m].

    Returns:
        The squared pelvis-to-goal distance ‖p − goal‖² [m²].

    Raises:
        ValueError: Mismatched shapes or a body id outside ``xpos``.
    """
    n = box_bodies.shape[0]
    if (max_torque.shape != tau.shape or thresholds.shape[0] != n or h.shape[0] != n
            or min_h.shape[1] != n
            or not 0 <= row < min_h.shape[0] or goal.shape[0] != 2 or qpos.shape[0] < 2
            or xpos.shape[1] != 3):
        raise ValueError("step_metrics_nb: mismatched shapes")
    for i in range(tau.shape[0]):
        magnitude = abs(tau[i])
        if magnitude > max_torque[i] or magnitude != magnitude:
            max_torque[i] = magnitude
    x, y = qpos[0], qpos[1]
    for i in range(n):
        body = box_bodies[i]
        if not 0 <= body < xpos.shape[0]:
            raise ValueError("step_metrics_nb: box body outside xpos")
        dx, dy = x - xpos[body, 0], y - xpos[body, 1]
        h[i] = (dx * dx + dy * dy) - thresholds[i]
        if h[i] < min_h[row, i]:
            min_h[row, i] = h[i]
    dx, dy = x - goal[0], y - goal[1]
    return dx * dx + dy * dy


@dataclass
class EpisodeMetrics:
    """Running metrics of one episode (what ``summary.json`` reports).

    Per box name: ``min_h`` (barrier at the true pelvis after probing), ``min_h_probing``
    (during probing, when touching the boxes is the point), ``min_h_planner`` (at the safety
    planner's state), ``min_clearance`` and ``min_clearance_probing`` (the robot's true gap to
    each box's circumscribed cylinder), ``max_tracking_lag`` (after probing, the largest
    ‖φ − B‖ − ‖p − B‖, how much nearer box B the true pelvis p stood than the planner state
    φ, over the planner ticks with φ within `TRACKING_NEAR_M` of the planner barrier's zero
    level: what ``safety.margin.fit_margin`` bounds by the tracking margin e). The first
    two are kept per box in ``true_min_h`` (rows `_NAVIGATION`, `_PROBING`), which
    `step_metrics_nb` updates every control tick. The walls' barriers and clearances are in
    the same dicts under their names (their minima of the true barrier in ``wall_min_h``,
    same rows).
    """

    nu: int
    box_names: tuple[str, ...]
    ticks: int = 0
    saturated_ticks: int = 0
    max_torque: NDArray[np.float64] = field(init=False)
    reached_time: float | None = None
    standing_time: float = 0.0
    yaw_errors: list[float] = field(default_factory=list)
    step_lengths_x: list[float] = field(default_factory=list)
    footsteps: list[tuple[float, float, float, float]] = field(default_factory=list)
    true_min_h: NDArray[np.float64] = field(init=False)
    min_h_planner: dict[str, float] = field(init=False)
    min_clearance: dict[str, float] = field(init=False)
    min_clearance_probing: dict[str, float] = field(init=False)
    max_tracking_lag: dict[str, float] = field(init=False)
    filter_status: dict[str, int] = field(default_factory=dict)
    first_fallback_s: float | None = None
    max_slack: float = 0.0
    max_dob_correction: list[float] = field(default_factory=lambda: [0.0, 0.0])
    max_dob_estimate: list[float] = field(default_factory=lambda: [0.0, 0.0])
    wall_names: tuple[str, ...] = ()
    wall_min_h: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        self.max_torque = np.zeros(self.nu)
        self.true_min_h = np.full((2, len(self.box_names)), math.inf)
        self.wall_min_h = np.full((2, len(self.wall_names)), math.inf)
        for key in ("min_h_planner", "min_clearance", "min_clearance_probing"):
            setattr(self, key, dict.fromkeys(self.box_names + self.wall_names, math.inf))
        self.max_tracking_lag = dict.fromkeys(self.box_names, -math.inf)

    def _by_name(self, row: int) -> dict[str, float]:
        return (dict(zip(self.box_names, self.true_min_h[row].tolist(), strict=True))
                | dict(zip(self.wall_names, self.wall_min_h[row].tolist(), strict=True)))

    @property
    def min_h(self) -> dict[str, float]:
        """Smallest barrier at the true pelvis after probing, per box and wall [m²]."""
        return self._by_name(_NAVIGATION)

    @property
    def min_h_probing(self) -> dict[str, float]:
        """Smallest barrier at the true pelvis during probing, per box and wall [m²]."""
        return self._by_name(_PROBING)


class EpisodeAccount:
    """Accumulates the metrics, the force samples and the log of one episode.

    :meth:`update` runs after every control tick: what follows from the record alone
    (footsteps, observer maxima, the safety planner's record, force samples) is done once per
    new record, and the sampled true state (torques, goal, barrier at the true pelvis) by one
    compiled kernel.

    Args:
        scene: The episode's scene.
        data: Its simulation state.
        goal: Goal x, y [m].
        goal_tolerance: Distance at which the goal counts as reached [m].
        barrier_thresholds: r_i² + ζ_i of each box's barrier on the true pelvis [m²].
        box_radii: Circumscribed footprint radius of each box [m].
        box_heights: Height of each box [m].
        log_every: Simulation steps per log row.
        walls: Each wall's barrier on the true pelvis (ρ its half thickness plus the robot's
            reach at box height, no tracking term), by name.
        wall_half_thickness: Half thickness of each wall [m] (its clearance).
    """

    def __init__(self, scene: Scene, data: mujoco.MjData, goal: NDArray[np.float64],
                 goal_tolerance: float, barrier_thresholds: list[float],
                 box_radii: list[float], box_heights: list[float], log_every: int,
                 walls: dict[str, SegmentBarrier] | None = None,
                 wall_half_thickness: list[float] | None = None) -> None:
        self.scene = scene
        self.data = data
        self.goal = goal
        self.goal_tolerance = goal_tolerance
        self.barrier_thresholds = barrier_thresholds
        self.box_radii = box_radii
        self.box_heights = box_heights
        self.log_every = log_every
        model, layout = scene.model, scene.layout
        walls = walls or {}
        self.metrics = EpisodeMetrics(model.nu, scene.box_names, wall_names=tuple(walls))
        self._walls = tuple(walls.values())
        self._wall_lines = tuple(SegmentBarrier(w.start, w.end, half) for w, half in
                                 zip(self._walls, wall_half_thickness or (), strict=True))
        # (box, true force, f_cm, f_imp, paper blend, inverse dynamics): forces on the box [N].
        self.force_samples: list[tuple] = []
        self.log: dict[str, list] = {key: [] for key in LOG_KEYS}
        self._capsules = capsule_geoms(model, layout.robot_geoms)
        boxes = box_geoms(model, scene.box_bodies)
        self._box_forces = ContactForceReader(model, layout.robot_geoms, boxes)
        self.contacts = ContactLedger(model, layout.robot_geoms, boxes, scene.box_names,
                                      layout.foot_geoms, layout.pelvis_body)
        self._timestep = float(model.opt.timestep)
        # MjData's arrays keep their buffers for the life of the data: one view each suffices.
        self._qpos, self._xpos = data.qpos, data.xpos
        self._box_bodies = np.array(scene.box_bodies, dtype=np.intp)
        self._thresholds = np.array(barrier_thresholds, dtype=float)
        self._box_radii = np.array(box_radii, dtype=float)
        self._box_heights = np.array(box_heights, dtype=float)
        self._h = np.zeros(len(scene.box_bodies))  # barrier of each box at this step [m²]
        self._goal = np.array(goal, dtype=float)
        # Squared distance beyond which the goal is surely not within the tolerance.
        self._near_goal_sq = (goal_tolerance * (1.0 + _GOAL_SLACK)) ** 2
        self._record: TickRecord | None = None
        self._min_h_row = _NAVIGATION
        self._plan: PlannerStep | None = None
        self._step_count = 0

    def update(self, tick: int, steps: int, record: TickRecord, tau: NDArray[np.float64],
               saturated: bool, push: NDArray[np.float64]) -> None:
        """Account for a control tick's ``steps`` simulation steps, the last ``tick``.

        The per-step metrics are sampled at the tick's last step; a log row is written when
        the tick covers a multiple of ``log_every``.

        Args:
            tick: Index of the tick's last simulation step.
            steps: Simulation steps in the tick.
            record: The controller's latest control-tick record.
            tau: Joint torques applied in the last step [N·m].
            saturated: Whether a motor was at its limit in the last step.
            push: External force on the pelvis in the last step, world (3,) [N].
        """
        metrics = self.metrics
        metrics.ticks += 1
        metrics.saturated_ticks += saturated
        if record is not self._record:
            self._record = record
            self._new_record(record)
        gait = record.gait
        if gait.mode == "stand":
            metrics.standing_time += steps * self._timestep
        self.contacts.update(self.data, steps * self._timestep, record.probing,
                             gait.stance ^ 1 if gait.mode == "walk" else -1)
        goal_sq = step_metrics_nb(tau, metrics.max_torque, self._qpos, self._xpos,
                                  self._box_bodies, self._thresholds, self._h,
                                  metrics.true_min_h, self._min_h_row, self._goal)
        if self._walls:
            pelvis = (float(self._qpos[0]), float(self._qpos[1]))
            row = metrics.wall_min_h[self._min_h_row]
            for j, wall in enumerate(self._walls):
                row[j] = min(row[j], wall.value(pelvis))
        # The scalar d² only rules out the steps far from the goal; the test itself is the
        # norm's (a BLAS dot product, rounded differently), so the time matches it exactly.
        if (metrics.reached_time is None and goal_sq <= self._near_goal_sq
                and np.linalg.norm(self._qpos[0:2] - self.goal) <= self.goal_tolerance):
            metrics.reached_time = float(self.data.time)
        if tick // self.log_every != (tick - steps) // self.log_every:
            self._log(record, tau, push, record.probing)

    def _new_record(self, record: TickRecord) -> None:
        """What changes with the controller's record only: called once per new record."""
        d, metrics, scene = self.data, self.metrics, self.scene
        # Probing touches the boxes on purpose: its barrier values are kept apart from those
        # of the navigation phase, which the safety filter is responsible for.
        self._min_h_row = _PROBING if record.probing else _NAVIGATION
        observed = record.dob_estimate is not None
        if observed and record.step is not None:
            _keep_max_abs(metrics.max_dob_correction, record.step.correction)
        gait = record.gait
        if gait.step_count != self._step_count:
            self._step_count = gait.step_count
            assert gait.last_pivot is not None  # a foot has landed
            metrics.step_lengths_x.append(float(gait.last_step[0]))
            metrics.footsteps.append((float(d.time), float(gait.last_step[0]),
                                      float(gait.last_pivot[0]), float(gait.last_pivot[1])))
            if record.dob_estimate is not None:
                _keep_max_abs(metrics.max_dob_estimate, record.dob_estimate)
        plan = record.command.safety
        if plan is not None and plan is not self._plan:
            self._plan = plan
            if not record.probing:
                self._track_lag(plan)
            for name, h in zip(scene.box_names + metrics.wall_names,
                               plan.h.tolist() + plan.wall_h.tolist(), strict=True):
                metrics.min_h_planner[name] = min(metrics.min_h_planner[name], h)
            status = plan.result.status
            metrics.filter_status[status] = metrics.filter_status.get(status, 0) + 1
            if status == "fallback" and metrics.first_fallback_s is None:
                metrics.first_fallback_s = float(d.time)
            metrics.max_slack = max(metrics.max_slack, *plan.result.slack, 0.0)
        interaction = record.interaction
        if interaction is None:
            return
        in_contact = interaction.in_contact.tolist()
        if True in in_contact:
            # Ground truth for the force estimate (metrics only): MuJoCo's contact forces of
            # the robot on the box in contact (the first), read after the completed step.
            box = in_contact.index(True)
            self.force_samples.append((box, self._box_forces(d)[box],
                                       interaction.force_cm.copy(),
                                       interaction.force_imp.copy(),
                                       interaction.force_paper.copy(),
                                       interaction.force_id.copy()))

    def _track_lag(self, plan: PlannerStep) -> None:
        """Update ``max_tracking_lag`` from a planner tick and the true pelvis and boxes.

        The planner's keep-out radius ρ_i of box i follows from its barrier value at φ,
        h_i = ‖φ − B_i‖² − ρ_i².
        """
        px, py = float(self._qpos[0]), float(self._qpos[1])
        phi_x, phi_y = float(plan.position[0]), float(plan.position[1])
        lags = self.metrics.max_tracking_lag
        for name, body, h in zip(self.scene.box_names, self.scene.box_bodies, plan.h.tolist(),
                                 strict=True):
            bx, by = float(self._xpos[body, 0]), float(self._xpos[body, 1])
            plan_distance = math.hypot(phi_x - bx, phi_y - by)
            keep_out_sq = plan_distance * plan_distance - h
            if keep_out_sq > 0.0 and plan_distance - math.sqrt(keep_out_sq) <= TRACKING_NEAR_M:
                lag = plan_distance - math.hypot(px - bx, py - by)
                if lag > lags[name]:
                    lags[name] = lag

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
        boxes = self._xpos[self._box_bodies]
        log["boxes"].append(boxes.reshape(-1))
        probe = record.command.probe
        log["probe_box"].append(-1 if probe is None or probe.box is None else probe.box)
        boxes_xy = boxes[:, :2]
        clearance = disk_clearances_nb(d.geom_xpos, d.geom_xmat, scene.model.geom_size,
                                       self._capsules, boxes_xy, self._box_radii,
                                       self._box_heights)
        log["clearance"].append(clearance)
        worst = metrics.min_clearance_probing if probing else metrics.min_clearance
        for name, c in zip(scene.box_names, clearance.tolist(), strict=True):
            worst[name] = min(worst[name], c)
        if self._wall_lines:
            gaps = wall_clearances(d.geom_xpos, d.geom_xmat, scene.model.geom_size,
                                   self._capsules, self._wall_lines)
            for name, c in zip(metrics.wall_names, gaps.tolist(), strict=True):
                worst[name] = min(worst[name], c)
        log["h"].append(self._h.copy())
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
