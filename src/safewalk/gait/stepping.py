"""The H-LIP stepping law of the walking controller, per plane, with its observers and speed gain.

Each control tick the law takes the pre-impact state x̂⁻ predicted on the current stance and
returns the step of the current swing per plane (heading frame):

    u = u^H + K (x̂⁻ − x^H) + d,   then the step limits,

on the target orbit of each plane (P1 sagittal, P2 lateral; ``safewalk.gait.hlip``), with d the
disturbance observer's correction (``safewalk.gait.dob``, the ``cbf-dob`` method; zero
without). At each touchdown the observers are updated with the state then measured and the
step that led to it, and a per-step speed gain g adapts the orbit velocity (1 + g) v_d to the
realised speed: with the stance toe passive the real pivot is not where the H-LIP puts it,
which biases the realised speed like a wrong gain (``docs/design.md`` §5.12).

With a :class:`CorrectionGate` the observers' correction acts only while the robot is at a box
(the interaction it is for), as the change since the contact began (``docs/design.md`` §5.16).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.biped import LEFT
from safewalk.config import DobConfig, HlipConfig
from safewalk.gait.dob import StepObserver, make_observer
from safewalk.gait.hlip import (
    HlipModel,
    StepPlanner,
    deadbeat_gain,
    lqr_gain,
    p1_orbit,
    p2_orbit,
    predict_preimpact,
    predict_preimpact_forced,
)
from safewalk.geometry import HeadingFrame


class Preimpact(NamedTuple):
    """H-LIP pre-impact state per plane on the current stance, heading frame.

    Attributes:
        p_x: Sagittal COM position relative to the stance pivot [m].
        v_x: Sagittal COM velocity [m/s].
        p_y: Lateral COM position relative to the stance pivot [m].
        v_y: Lateral COM velocity [m/s].
    """

    p_x: float
    v_x: float
    p_y: float
    v_y: float


class StepPlan(NamedTuple):
    """The step of the current swing, from the stance pivot, heading frame.

    Attributes:
        x: Sagittal step after the limits [m].
        y: Lateral step after the limits [m].
        correction: The observers' part of it before the limits, (sagittal, lateral) [m];
            zeros without observers.
        blocked_by: The box whose footprint shortened the step (``safewalk.gait.footholds``),
            or −1.
    """

    x: float
    y: float
    correction: tuple[float, float]
    blocked_by: int = -1


class CorrectionGate:
    """The observers' correction only while the robot is at a box, less what it held before.

    Walking free, an observer's estimate holds the H-LIP's model error (the passive toe's
    pivot shift), which the speed gain already corrects; the two then fight and the robot
    walks slower. The gate applies

        d_applied = w (d − d₀),

    d the observers' correction, d₀ its value when the gate last opened (it tracks d while
    closed), w ∈ [0, 1] ramping at 1/``ramp_s`` towards 1 while the pelvis is within ``reach``
    of a box (or was, within ``hold_s``) and towards 0 otherwise: the interaction's part of
    the estimate, switched in and out without a jump of the step.

    Args:
        reach: Distance from the pelvis to a box's footprint within which the robot is at
            the box [m], > 0.
        ramp_s: Time for w to go from 0 to 1 or back [s], > 0.
        hold_s: How long the gate stays open after the robot left the box [s], ≥ 0.

    Attributes:
        weight: The gate's w [-].
    """

    def __init__(self, reach: float, ramp_s: float = 0.5, hold_s: float = 1.0) -> None:
        if not (reach > 0.0 and ramp_s > 0.0 and hold_s >= 0.0):
            raise ValueError(f"CorrectionGate needs reach > 0, ramp_s > 0 and hold_s >= 0, "
                             f"got {reach!r}, {ramp_s!r}, {hold_s!r}")
        self.reach = reach
        self.ramp_s = ramp_s
        self.hold_s = hold_s
        self.weight = 0.0
        self._baseline = np.zeros(2)
        self._engaged_time = -math.inf  # when the robot was last at a box [s]
        self._time: float | None = None

    def reset(self) -> None:
        """Closed, no baseline, never at a box."""
        self.weight = 0.0
        self._baseline[:] = 0.0
        self._engaged_time = -math.inf
        self._time = None

    def update(self, t: float, distance: float) -> None:
        """Advance w to time ``t`` [s], the pelvis ``distance`` [m] from the nearest box."""
        if distance <= self.reach:
            self._engaged_time = t
        dt = 0.0 if self._time is None else max(t - self._time, 0.0)
        self._time = t
        rate = dt / self.ramp_s
        if t - self._engaged_time <= self.hold_s:
            self.weight = min(self.weight + rate, 1.0)
        else:
            self.weight = max(self.weight - rate, 0.0)

    def apply(self, correction: NDArray[np.float64]) -> tuple[float, float]:
        """W (d − d₀) for the observers' correction d (sagittal, lateral) [m]."""
        if self.weight == 0.0:
            self._baseline[:] = correction
            return (0.0, 0.0)
        w = self.weight
        return (w * float(correction[0] - self._baseline[0]),
                w * float(correction[1] - self._baseline[1]))


class SteppingLaw:
    """H-LIP stepping with an LQR or deadbeat gain, optional observers and an adapted speed gain.

    Args:
        config: H-LIP parameters, step limits and speed-gain adaptation.
        dob: Observer parameters to run one observer per plane with, or None for none (only
            the ``cbf-dob`` method passes one; ``kind = "off"`` also means none).
        gate: Apply the observers' correction only through this gate (the controller feeds it
            the pelvis's distance to the boxes); None: always, as the paper does.

    Attributes:
        model: The H-LIP of the gait.
        gain: The stepping gain K [1, s] that ``config.stepping_gain`` asks for.
        observers: (sagittal, lateral) observers, or None.
        gate: The correction's gate, or None.
        dob: The observers' configuration, or None without observers.
        speed_gain: Adapted speed gain g per plane (sagittal, lateral) [-].
    """

    def __init__(self, config: HlipConfig, dob: DobConfig | None = None,
                 gate: CorrectionGate | None = None) -> None:
        self.config = config
        self.model = HlipModel(config.z0, config.t_ssp, config.t_dsp)
        if config.stepping_gain == "deadbeat":
            self.gain = deadbeat_gain(self.model)
        else:
            self.gain = lqr_gain(self.model, q=config.lqr_q, r=config.lqr_r)
        self._law = StepPlanner(self.model, self.gain)
        self.dob = dob if dob is not None and dob.kind != "off" else None
        self.observers: tuple[StepObserver, StepObserver] | None = None
        if self.dob is not None:
            self.observers = (make_observer(self.dob, self.model, self.gain),
                              make_observer(self.dob, self.model, self.gain))
        self.gate = gate if self.observers is not None else None
        # Orbits are linear in (velocity, width): tabulate the unit responses once instead of
        # solving the 2x2 fixed-point systems every tick (as Python floats: scalar math on
        # 2-vectors is faster than numpy's per-call overhead).
        self._p1_unit = _floats(p1_orbit(self.model, 1.0)[0])
        unit_v = p2_orbit(self.model, 1.0, 0.0)
        unit_w = p2_orbit(self.model, 0.0, 1.0)
        self._p2_velocity = (_floats(unit_v[0]), _floats(unit_v[1]))
        self._p2_width = (_floats(unit_w[0]), _floats(unit_w[1]))
        self._speed_gain_rates = np.array([config.speed_gain_rate,
                                           config.lateral_speed_gain_rate])
        self.speed_gain = np.zeros(2)
        self._correction = np.zeros(2)
        # The step of the last touchdown as the observers see it (``dob.step_input``), and the
        # law's latest step command (x, y), heading frame [m].
        self._observed_step = np.zeros(2)
        self._command = np.zeros(2)
        # Start (COM x, y [m], time [s]) of the current and of the previous step.
        self._step_start: tuple[NDArray[np.float64], float] = (np.zeros(2), 0.0)
        self._previous_start: tuple[NDArray[np.float64], float] | None = None

    def reset(self) -> None:
        """Back to rest: observers, correction, speed gain and step memory cleared."""
        if self.observers is not None:
            for observer in self.observers:
                observer.reset()
        self.speed_gain = np.zeros(2)
        self._correction[:] = 0.0
        if self.gate is not None:
            self.gate.reset()
        self._observed_step[:] = 0.0
        self._command[:] = 0.0

    def preimpact(self, frame: HeadingFrame, com: NDArray[np.float64],
                  com_velocity: NDArray[np.float64], pivot: NDArray[np.float64],
                  step_time: float, accel: tuple[float, float] = (0.0, 0.0)) -> Preimpact:
        """Pre-impact state per plane, predicted to the nominal end of the step.

        The COM relative to the stance pivot in the heading frame, flowed in closed form for
        the time left, max(T_SSP − t, 0) (past it, the measured state is the best estimate):
        ``safewalk.gait.hlip.predict_preimpact`` per plane, scalar math.

        Args:
            frame: The heading frame.
            com: COM position, world (3,) [m].
            com_velocity: COM velocity, world (3,) [m/s].
            pivot: Stance pivot, world (≥ 2,) [m].
            step_time: Time since the step began [s].
            accel: An external acceleration expected for the rest of the step, heading frame
                (sagittal, lateral) [m/s²] (a push the robot makes: ``hlip.
                predict_preimpact_forced``); zero for none.

        Returns:
            The predicted pre-impact state.
        """
        p_x, p_y = frame.local(float(com[0] - pivot[0]), float(com[1] - pivot[1]))
        v_x, v_y = frame.local(float(com_velocity[0]), float(com_velocity[1]))
        lam, time_left = self.model.lam, self.config.t_ssp - step_time
        if accel[0] != 0.0 or accel[1] != 0.0:
            return Preimpact(*predict_preimpact_forced(p_x, v_x, accel[0], time_left, lam),
                             *predict_preimpact_forced(p_y, v_y, accel[1], time_left, lam))
        return Preimpact(*predict_preimpact(p_x, v_x, time_left, lam),
                         *predict_preimpact(p_y, v_y, time_left, lam))

    def plan(self, x_pre: Preimpact, command: NDArray[np.float64], swing: int) -> StepPlan:
        """Step of the current swing per plane: H-LIP law, observer correction, then limits.

        The orbit velocity is the command scaled by the speed gain, (1 + g) v_d. With
        observers, their correction for the predicted pre-impact state is added before the
        limits, so the step-length limits hold whatever they estimate; it is previewed every
        tick and committed at touchdown with the state then measured. With a ``gate`` only its
        share of the correction is added (:class:`CorrectionGate`); ``correction`` in the plan
        is what was added.

        The lateral observer sees the raw heading-frame lateral state and step, signs
        alternating with the stance: the step-to-step relation x_{k+1} = A x_k + B u_k holds
        for any step sequence, so the P2 orbit leaves a zero residual and the estimate is the
        disturbance that is constant in the heading frame (a sideways push, a box pushed
        aside), which shifts both steps the same way. Mirroring one stance's state and step
        would break that relation (the mirrored sequence obeys −A, −B); a disturbance that
        alternates with the stance is near the step-rate Nyquist frequency, which the Q-filter
        attenuates.

        Args:
            x_pre: Predicted pre-impact state.
            command: Desired velocity v_d, heading frame (2,) [m/s].
            swing: Swing leg (0 left, 1 right).

        Returns:
            The step from the stance pivot.
        """
        hc = self.config
        vel_x = float(command[0] * (1.0 + self.speed_gain[0]))
        vel_y = float(command[1] * (1.0 + self.speed_gain[1]))
        # Left swing (right stance) takes step u_a after the pre-impact state x_a, the right
        # swing u_b (``p2_orbit``).
        period, width = self.model.step_period, hc.step_width
        p1 = self._p1_unit
        x_star = (vel_x * p1[0], vel_x * p1[1])
        side = 0 if swing == LEFT else 1
        unit_v, unit_w = self._p2_velocity[side], self._p2_width[side]
        x_lat = (vel_y * unit_v[0] + width * unit_w[0], vel_y * unit_v[1] + width * unit_w[1])
        u_lat = vel_y * period + (width if swing == LEFT else -width)
        step_x = self._law.step(x_pre[0:2], x_star, vel_x * period)
        step_y = self._law.step(x_pre[2:4], x_lat, u_lat)
        observers = self.observers
        if observers is not None:
            last, correction = self._observed_step, self._correction
            correction[0] = observers[0].preview(x_pre[0:2], float(last[0]))
            correction[1] = observers[1].preview(x_pre[2:4], float(last[1]))
            if self.gate is not None:
                correction[0], correction[1] = self.gate.apply(correction)
            assert self.dob is not None  # the observers come with their configuration
            limit = self.dob.max_correction
            correction[0] = min(max(float(correction[0]), -limit), limit)
            correction[1] = min(max(float(correction[1]), -limit), limit)
            step_x += float(correction[0])
            step_y += float(correction[1])
        step_x = min(max(step_x, -hc.step_x_max), hc.step_x_max)
        if swing == LEFT:
            step_y = min(max(step_y, hc.step_y_min), hc.step_y_max)
        else:
            step_y = min(max(step_y, -hc.step_y_max), -hc.step_y_min)
        if observers is not None:
            self._command[0], self._command[1] = step_x, step_y
        return StepPlan(step_x, step_y, (float(self._correction[0]), float(self._correction[1])))

    @property
    def dob_estimate(self) -> tuple[float, float] | None:
        """Step-equivalent disturbance estimate d̂ per plane [m], None without observers."""
        if self.observers is None:
            return None
        return (float(self.observers[0].matched_estimate),
                float(self.observers[1].matched_estimate))

    def start_step(self, t: float, com_xy: NDArray[np.float64]) -> None:
        """A swing begins at time ``t`` [s] with the COM at ``com_xy`` (world) [m]."""
        self._step_start = (com_xy, t)

    def touchdown(self, t: float, frame: HeadingFrame, x_pre: Preimpact | None,
                  realised_step: NDArray[np.float64], com_xy: NDArray[np.float64],
                  command: NDArray[np.float64]) -> None:
        """The swing foot landed: update the observers and the speed gain.

        Touchdown k: the pre-impact state x_k on the old stance follows the step u_{k−1} of
        the previous touchdown (the correction they return is not kept: the next swing's is
        previewed every tick). Then u_k is the step realised now (``step_input =
        "measured"``), or the law's last command of the swing that ended (``"commanded"``).

        The speed gain g adapts per step on the relative speed error, g ← clip(g + r (v_d − v)
        / v_d), only while |v_d| is large enough to measure a ratio: a gain, unlike an additive
        integral, cannot keep the robot creeping once the command is zero (it would walk into
        a box at a standoff). The lateral COM sways by about a step width every step, so its
        mean velocity is taken over two steps.

        Args:
            t: Time of the touchdown [s].
            frame: The heading frame.
            x_pre: Measured pre-impact state on the old stance (at the current time); None
                without observers.
            realised_step: The realised pivot-to-pivot step, heading frame (2,) [m].
            com_xy: COM position now, world (2,) [m].
            command: The desired velocity of the last tick, heading frame (2,) [m/s].
        """
        if self.observers is not None:
            assert self.dob is not None and x_pre is not None  # both come with the observers
            for plane, observer in enumerate(self.observers):
                observer.correction(x_pre[2 * plane:2 * plane + 2],
                                    float(self._observed_step[plane]))
            measured = self.dob.step_input == "measured"
            self._observed_step[:] = realised_step if measured else self._command
        start_com, start_time = self._step_start
        previous = self._previous_start
        duration = t - start_time
        if duration > 0.5 * self.model.t_ssp:
            hc = self.config
            realised = frame.to_local(com_xy - start_com) / duration
            if previous is not None:
                realised[1] = frame.to_local(com_xy - previous[0])[1] / (t - previous[1])
            measurable = np.abs(command) >= hc.speed_gain_min_command
            if previous is None:
                measurable[1] = False
            ratio_error = np.where(measurable, (command - realised)
                                   / np.where(measurable, command, 1.0), 0.0)
            self.speed_gain = np.clip(self.speed_gain + self._speed_gain_rates * ratio_error,
                                      -hc.speed_gain_max, hc.speed_gain_max)
        self._previous_start = self._step_start


def _floats(vector: NDArray[np.float64]) -> tuple[float, float]:
    """A 2-vector as Python floats."""
    return float(vector[0]), float(vector[1])
