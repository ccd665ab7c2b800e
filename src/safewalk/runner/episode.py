"""Closed-loop episodes: build the scene, step physics and controller, detect falls, write results.

``run_episode`` is what ``safewalk run`` calls. Each control tick is ``mj_step1`` → pushes and
controller (which commands the joint PD servos) → ``mj_step2`` and the tick's remaining
simulation steps in one ``mj_step`` call (each step on its own when a push is on, so that the
push starts and ends on its own step). The metrics, the fall and divergence checks and the
``on_step`` callback run once per control tick (every 2 ms by default): the torque and barrier
metrics are those of the tick's last step. The run ends at the scenario's duration or
earlier with a status: ``fell`` (pelvis below ``FALL_HEIGHT`` or a robot geom other than a foot
touching the floor), ``diverged`` (the simulation blew up: a non-finite or exploding state, or
MuJoCo flagged a bad state and reset it; or a controller layer produced a non-finite value, a
`ControlFault`). ``reached`` means the pelvis came within the goal tolerance and the robot was
still up at the end; ``blocked`` that it never was, the safety planner stalled in front of the
boxes and the detour stage found no route to the goal (``safewalk.behaviour.detour``): it
stood at a safe standoff to the end; otherwise ``timeout``.

Faults never escape as exceptions: the summary names them (``status_detail`` always says why
the run ended; ``fault`` gives the layer, time and message of a divergence) and each is logged
once as a WARNING on the ``safewalk.runner`` logger. Problems the run survives degrade it and
are listed in ``warnings`` (also logged): safety-filter brake fallbacks, force samples dropped
as non-finite, a probed box with no contact samples (its mass stays unknown).

MuJoCo's contact forces are read here for metrics only; the controller never sees them.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numba
import numpy as np

from safewalk.control.factory import build_controller
from safewalk.faults import ControlFault, max_abs
from safewalk.kernel_types import B1, F1, F8, I1, I1_32_ANY, I8
from safewalk.methods import method_spec
from safewalk.runner.metrics import LOG_RATE_HZ, EpisodeAccount
from safewalk.runner.summary import build_summary, fall_cause, status_detail, warnings
from safewalk.safety.cbf import SegmentBarrier, footprint_radius, margin_for_extent
from safewalk.scenario import Scenario
from safewalk.world.scene import BoxSpec, Scene, build_scene
from safewalk.world.truth import FLOOR_GEOM

FALL_HEIGHT = 0.55  # pelvis height below which the robot has fallen [m]
DIVERGED_SPEED = 100.0  # generalised velocity magnitude that counts as divergence
# MuJoCo's warnings that mean the simulation became invalid. On a bad acceleration MuJoCo
# resets the state to the model's default pose and goes on, so a finite state alone is no proof.
# Keyed by the warnings' integer values, which the compiled check takes as an array.
_BAD_STATE_WARNINGS = {
    int(mujoco.mjtWarning.mjWARN_BADQPOS): "bad qpos",
    int(mujoco.mjtWarning.mjWARN_BADQVEL): "bad qvel",
    int(mujoco.mjtWarning.mjWARN_BADQACC): "bad qacc (MuJoCo reset the state)",
    int(mujoco.mjtWarning.mjWARN_BADCTRL): "bad ctrl",
}
_BAD_STATE_CODES = np.array(list(_BAD_STATE_WARNINGS), dtype=np.int64)
_NO_GEOMS = np.zeros(0, dtype=np.int32)  # the contact geoms when there is no contact

# Codes of `state_check_nb`: the state is valid and the robot up, or the first reason it is not,
# divergence before a fall (a blown-up state may also lie on the floor).
CHECK_OK, CHECK_NON_FINITE, CHECK_SPEED, CHECK_WARNING, CHECK_LOW, CHECK_FLOOR = range(6)


@numba.njit((F1, F1, I1_32_ANY, I1, F8, F8, I1_32_ANY, I1_32_ANY, I8, I8, B1), cache=True)
def state_check_nb(qpos: np.ndarray, qvel: np.ndarray, warnings: np.ndarray,
                   bad_warnings: np.ndarray, max_speed: float, fall_height: float,
                   geom1: np.ndarray, geom2: np.ndarray, ncon: int, floor: int,
                   watched: np.ndarray) -> tuple[int, int]:
    """The divergence and fall checks of a control tick in one pass.

    In order: a non-finite ``qpos`` or ``qvel``; a generalised velocity |q̇_i| beyond
    ``max_speed``; a MuJoCo warning of ``bad_warnings`` counted; the pelvis height
    ``qpos[2]`` below ``fall_height`` [m]; a geom that ``watched`` flags touching ``floor``.

    Args:
        qpos: ``MjData.qpos``.
        qvel: ``MjData.qvel``.
        warnings: ``MjData.warning.number``, the count of each MuJoCo warning.
        bad_warnings: The warnings that mean an invalid state.
        max_speed: Largest valid |q̇_i| [m/s or rad/s].
        fall_height: Pelvis height below which the robot has fallen [m].
        geom1: ``MjData.contact.geom1``.
        geom2: ``MjData.contact.geom2``.
        ncon: Number of contacts.
        floor: Geom id of the floor.
        watched: Per geom id, whether its floor contact counts as a fall.

    Returns:
        ``(code, detail)``: a ``CHECK_*`` code; the entry of ``bad_warnings`` for
        ``CHECK_WARNING``, the geom for ``CHECK_FLOOR``, else −1.
    """
    for v in qpos:
        if not math.isfinite(v):
            return CHECK_NON_FINITE, -1
    speed = 0.0
    for v in qvel:
        if not math.isfinite(v):
            return CHECK_NON_FINITE, -1
        speed = max(speed, abs(v))
    if speed > max_speed:
        return CHECK_SPEED, -1
    for k in range(bad_warnings.shape[0]):
        if warnings[bad_warnings[k]] > 0:
            return CHECK_WARNING, k
    if qpos[2] < fall_height:
        return CHECK_LOW, -1
    for i in range(ncon):
        if geom1[i] == floor:
            other = geom2[i]
        elif geom2[i] == floor:
            other = geom1[i]
        else:
            continue
        if watched[other]:
            return CHECK_FLOOR, other
    return CHECK_OK, -1


_NO_PUSH = np.zeros(3)
_NO_PUSH.flags.writeable = False

_LOG = logging.getLogger(__name__)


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
        cfg = scenario.controller
        boxes = [BoxSpec.from_obstacle(o) for o in scenario.obstacles]
        self.scene: Scene = build_scene(boxes, timestep=1.0 / cfg.rates.pd_hz,
                                        walls=scenario.walls)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = self.scene.home_qpos(scenario.start, scenario.start_yaw)
        mujoco.mj_forward(self.model, self.data)
        self.controller = build_controller(self.scene, scenario, spec, seed, probing)
        radii = [footprint_radius(o.size[:2]) for o in scenario.obstacles]
        self._box_radii = radii
        # r_i² + ζ_i of each box's barrier on the true pelvis, the margin covering the robot's
        # reach at box height (no tracking term): h_i ≥ 0 means the robot cannot touch box i.
        self._barrier_threshold = [r * r + margin_for_extent(r, cfg.safety.extent)
                                   for r in radii]
        log_every = max(1, round(1.0 / (LOG_RATE_HZ * self.model.opt.timestep)))
        self.account = EpisodeAccount(
            self.scene, self.data, np.asarray(scenario.goal), cfg.navigation.goal_tolerance,
            self._barrier_threshold, radii, [o.size[2] for o in scenario.obstacles], log_every,
            walls={w.name: SegmentBarrier(w.start, w.end, 0.5 * w.thickness + cfg.safety.extent)
                   for w in scenario.walls},
            wall_half_thickness=[0.5 * w.thickness for w in scenario.walls])
        layout = self.scene.layout
        # Geoms whose contact with the floor is a fall: the robot's, but for its feet.
        self._non_foot = np.zeros(self.model.ngeom, dtype=bool)
        self._non_foot[layout.robot_geoms] = True
        self._non_foot[layout.foot_geoms] = False
        self._floor = self.model.geom(FLOOR_GEOM).id
        # MjData's state and warning arrays keep their buffers for the life of the data (the
        # contact list does not: it is read each check).
        self._qpos, self._qvel, self._warnings = (self.data.qpos, self.data.qvel,
                                                  self.data.warning.number)
        # Called with the data after every control tick (kinematics computed), e.g. a video
        # recorder.
        self.on_step: Callable[[mujoco.MjData], None] | None = None
        # The two halves of a physics step and whole steps, as attributes so that a profiler
        # can time them.
        self._step1 = mujoco.mj_step1
        self._step2 = mujoco.mj_step2
        self._steps = mujoco.mj_step

    @property
    def metrics(self) -> Any:
        """The running metrics (``EpisodeAccount.metrics``)."""
        return self.account.metrics

    @property
    def log(self) -> dict[str, list]:
        """The time-series log, one row per log tick."""
        return self.account.log

    @property
    def force_samples(self) -> list[tuple]:
        """(box, true force, f_cm, f_imp, paper blend, inverse dynamics) per contact tick [N]."""
        return self.account.force_samples

    def _push_force(self, t: float) -> np.ndarray:
        """The external force on the pelvis at time ``t``, world (3,) [N] (read-only)."""
        if not self.scenario.pushes:
            return _NO_PUSH
        force = np.zeros(3)
        for push in self.scenario.pushes:
            if push.start_s <= t < push.start_s + push.duration_s:
                force += push.force_n
        return force

    def _check(self) -> tuple[str, str]:
        """Whether the run ends here: ``("diverged" | "fell", why)``, else ``("", "")``.

        One compiled pass (`state_check_nb`) for the state's validity and the fall; the message
        is formed only when a check fails.
        """
        d = self.data
        ncon = d.ncon
        if ncon:
            contact = d.contact
            geom1, geom2 = contact.geom1, contact.geom2
        else:
            geom1 = geom2 = _NO_GEOMS
        code, detail = state_check_nb(self._qpos, self._qvel, self._warnings, _BAD_STATE_CODES,
                                      DIVERGED_SPEED, FALL_HEIGHT, geom1, geom2, ncon,
                                      self._floor, self._non_foot)
        if code == CHECK_OK:
            return "", ""
        if code == CHECK_NON_FINITE:
            return "diverged", "non-finite simulation state"
        if code == CHECK_SPEED:
            speed = max_abs(d.qvel)
            return "diverged", f"generalised velocity {speed:.3g} beyond {DIVERGED_SPEED:g}"
        if code == CHECK_WARNING:
            what = _BAD_STATE_WARNINGS[int(_BAD_STATE_CODES[detail])]
            return "diverged", f"MuJoCo warning: {what}"
        if code == CHECK_LOW:
            return "fell", f"pelvis height {d.qpos[2]:.3f} m below {FALL_HEIGHT} m"
        body = self.model.body(self.model.geom_bodyid[detail]).name
        name = self.model.geom(detail).name
        what = f"geom '{name}'" if name else f"geom {detail}"
        return "fell", f"robot {what} of body '{body}' touched the floor"

    def run(self, progress: bool = False) -> dict[str, Any]:
        """Simulate to the end or to a terminal event; return the summary dict."""
        m, d, ctrl, account = self.model, self.data, self.controller, self.account
        scenario = self.scenario
        n_steps = round(scenario.duration_s / m.opt.timestep)
        every = ctrl.control_every
        pelvis = self.scene.layout.pelvis_body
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
        step1, step2, steps = self._step1, self._step2, self._steps
        step1(m, d)
        ctrl.reset(d)
        on_step = self.on_step
        pushes = bool(scenario.pushes)
        try:
            push = _NO_PUSH
            for first in range(0, n_steps, every):
                chunk = min(every, n_steps - first)
                if pushes:
                    push = self._push_force(d.time)
                    d.xfrc_applied[pelvis, :3] = push
                ctrl.tick(d)
                step2(m, d)
                if pushes:
                    for _ in range(chunk - 1):
                        push = self._push_force(d.time)
                        d.xfrc_applied[pelvis, :3] = push
                        steps(m, d)
                elif chunk > 1:
                    steps(m, d, chunk - 1)
                ctrl.read_motors(d)
                tick = first + chunk - 1  # the index of the tick's last simulation step
                assert ctrl.record is not None  # set by the tick
                account.update(tick, chunk, ctrl.record, ctrl.tau, ctrl.saturated, push)
                reached = account.metrics.reached_time
                if stop_after is not None and reached is not None and (
                        d.time >= reached + stop_after):
                    break
                ended, reason = self._check()
                if ended:
                    status = ended
                    if ended == "diverged":
                        # After a MuJoCo reset d.time restarted: report the last good check.
                        fault = {"layer": "physics", "time_s": max(float(d.time), checked),
                                 "message": reason}
                    break
                checked = float(d.time)
                step1(m, d)
                if on_step is not None:
                    # After mj_step1, so xpos/xmat match the new qpos (what a renderer draws).
                    on_step(d)
                if bar is not None and tick // 2000 != (first - 1) // 2000:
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
        detour = ctrl.detour_report()
        if status == "timeout" and account.metrics.reached_time is not None:
            status = "reached"
        elif status == "timeout" and detour is not None and detour.blocked:
            status = "blocked"
        report = ctrl.report()
        summary = build_summary(scenario, self.method, self.seed, status, wall, self.scene, d,
                                account, ctrl.record, ctrl.composition, report,
                                self._barrier_threshold, self._box_radii, detour)
        summary["status_detail"] = status_detail(status, reason, fault, float(d.time), summary,
                                                 [w.name for w in scenario.walls])
        summary["fall_cause"] = fall_cause(summary, float(d.time), ctrl.record is not None
                                           and ctrl.record.probing)
        summary["fault"] = fault
        probe = ctrl.behaviour.probe
        abandoned = [self.scene.box_names[i] for i in (probe.abandoned if probe else ())]
        summary["probe_abandoned"] = abandoned
        summary["warnings"] = warnings(account, report, self.scene.box_names) + [
            f"probing: box {name!r} abandoned unprobed (its standoff not reached in "
            f"{scenario.controller.probe.approach_max_steps} steps); its mass is unknown"
            for name in abandoned]
        if status in ("fell", "diverged"):
            _LOG.warning("%s", summary["status_detail"])
        for warning in summary["warnings"]:
            _LOG.warning("%s", warning)
        return summary
