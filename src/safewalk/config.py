"""Controller parameters: the one place that owns every gain, rate and limit.

Each dataclass is one table of the scenario's ``[controller]`` section; the field names are the
TOML keys (``controller.hlip.t_ssp``). Defaults are the shipped configuration. The scenario loader
validates a user's table against these dataclasses generically (unknown keys, types, ranges in
``__post_init__``), so adding a field here is all it takes to expose a new parameter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, get_args

from safewalk.ranges import Range, out_of_range, positive
from safewalk.safety.filters import FILTERS


def _require_divides(slow: str, slow_hz: float, fast: str, fast_hz: float) -> None:
    """Raise a ValueError naming both keys unless ``fast_hz`` / ``slow_hz`` is an integer ≥ 1."""
    ratio = fast_hz / slow_hz
    if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
        raise ValueError(f"controller.{slow} must divide controller.{fast}")


def _check_ranges(owner: str, config: object, ranges: Mapping[str, Range]) -> None:
    """Check each named field of ``config`` against its range (`out_of_range`).

    Raises:
        ValueError: Naming ``controller.<owner>.<key>``, the range and the value.
    """
    bad = out_of_range(config, ranges)
    if bad is not None:
        raise ValueError(f"controller.{owner}.{bad[0]} {bad[1]}")


# The accepted range of every numeric parameter, per table (checked in ``__post_init__``).
_HLIP_RANGES = {
    "z0": positive(2.0, "m"), "t_ssp": positive(2.0, "s"), "t_dsp": Range(0.0, 2.0, "s"),
    "step_width": positive(1.0, "m"), "lqr_q": Range(0.0, 1e6), "lqr_r": positive(1e6),
    "step_x_max": positive(1.5, "m"), "step_y_max": positive(1.5, "m"),
    "speed_gain_rate": Range(0.0, 1.0), "lateral_speed_gain_rate": Range(0.0, 1.0),
    "speed_gain_max": Range(0.0, 2.0), "speed_gain_min_command": Range(0.0, 5.0, "m/s"),
}
_SWING_RANGES = {
    "apex_height": positive(1.0, "m"), "strike_depth": Range(0.0, 0.2, "m"),
    "late_touchdown_phase": Range(1.0, 3.0),
}
_GAINS_RANGES = {
    key: Range(0.0, 1e5, unit) for key, unit in (
        ("stance_kp", "N·m/rad"), ("stance_kd", "N·m·s/rad"), ("swing_kp", "N·m/rad"),
        ("swing_kd", "N·m·s/rad"), ("double_kp", "N·m/rad"), ("double_kd", "N·m·s/rad"))
}
_TASK_RANGES = {
    "com_height_damping_time": Range(0.0, 1.0, "s"), "pelvis_damping_time": Range(0.0, 1.0, "s"),
}
_NAVIGATION_RANGES = {
    "kp": positive(20.0, "1/s"), "speed_max": positive(3.0, "m/s"),
    "lateral_speed_max": positive(3.0, "m/s"), "backward_speed_max": positive(3.0, "m/s"),
    # The reference may run far ahead (the walk scenarios use 100 m/s: speed_max sets the pace).
    "ref_speed": positive(1e3, "m/s"),
    "accel_max": positive(20.0, "m/s²"), "goal_tolerance": positive(10.0, "m"),
    "turn_step_max": Range(0.0, 0.4, "rad"), "turn_in_place": Range(0.0, math.pi, "rad"),
    "turn_min_distance": Range(0.0, 100.0, "m"),
}
_RATES_RANGES = {key: positive(1e5, "Hz") for key in ("pd_hz", "planner_hz", "behaviour_hz")}
_PROBE_RANGES = {
    "standoff": positive(1.0, "m"), "kick_depth": positive(0.5, "m"),
    "max_reach": positive(1.0, "m"), "kick_apex_height": positive(0.5, "m"),
    "position_tolerance": positive(1.0, "m"), "dwell_steps": Range(0, 1000, "steps"),
    "approach_max_steps": Range(1, 100000, "steps"),
    "settle_steps": Range(0, 1000, "steps"), "foot_offset": Range(0.0, 0.5, "m"),
    "transit_backoff": Range(0.0, 2.0, "m"), "transit_lateral_tolerance": positive(1.0, "m"),
    "retreat": Range(0.0, 2.0, "m"), "max_pokes": Range(1, 100),
    "repoke_reach_gain": Range(0.0, 10.0),
}
_ESTIMATION_RANGES = {"gamma": Range(0.0, 1.0), "force_scale": positive(100.0)}
_SAFETY_RANGES = {
    "rate_hz": positive(1e4, "Hz"), "k1": positive(1e3, "1/s"), "k2": positive(1e3, "1/s"),
    "weight": Range(0.0, 1e6, "1/m²"), "accel_max": positive(100.0, "m/s²"),
    "velocity_gain": positive(1e3, "1/s"), "tracking_gain": positive(1e3, "1/s"),
    "max_lead": positive(10.0, "m"), "extent": Range(0.0, 2.0, "m"),
    "tracking_margin": Range(0.0, 1.0, "m"), "k_brake": positive(1e3, "1/s"),
    "push_capability_n": positive(1e12, "N"), "push_sigmas": Range(0.0, 10.0),
}
_FOOTHOLD_RANGES = {
    "clearance": Range(0.0, 0.5, "m"), "push_depth": Range(0.0, 0.5, "m"),
    "stop_depth": Range(-0.5, 0.5, "m"), "push_force_gain": Range(0.0, 10.0),
    "contact_tolerance": Range(0.0, 0.5, "m"), "poke_trigger": Range(0.0, 1.0, "m"),
    "poke_interval_steps": Range(0, 100, "steps"), "min_overlap": Range(-0.5, 0.5, "m"),
    "push_overlap": Range(-0.5, 0.5, "m"), "slow_horizon": Range(0.0, 5.0, "m"),
    "slow_gain": Range(0.0, 100.0, "1/s"), "push_speed": Range(0.0, 2.0, "m/s")}
_ROUTE_RANGES = {
    "stall_speed": Range(0.0, 1.0, "m/s"), "stall_time_s": Range(0.0, 60.0, "s"),
    "replan_hz": positive(100.0, "Hz"), "clearance": Range(0.0, 2.0, "m"),
    "sides": Range(3, 64), "hysteresis": Range(0.0, 10.0, "m"),
}
_DOB_RANGES = {"cutoff_hz": positive(1e3, "Hz"), "order": Range(1, 10),
               "contact_reach": Range(0.0, 5.0, "m"), "max_correction": positive(1.5, "m")}


SteppingGain = Literal["lqr", "deadbeat"]
"""How the H-LIP stepping gain is designed (``HlipConfig.stepping_gain``)."""
STEPPING_GAINS: tuple[SteppingGain, ...] = get_args(SteppingGain)


@dataclass(frozen=True)
class HlipConfig:
    """H-LIP step-to-step model and stepping law.

    Attributes:
        z0: Nominal COM height above the stance foot [m].
        t_ssp: Single-support duration [s].
        t_dsp: Double-support duration of the H-LIP model [s] (0 = plain LIP).
        step_width: Nominal lateral distance between the feet on the P2 orbit [m].
        stepping_gain: Design of the stepping gain K [1, s] of u = u^H + K (x − x^H):
            ``"lqr"`` (the discrete LQR of ``lqr_q`` and ``lqr_r``, the shipped gait) or
            ``"deadbeat"`` (K = [1, T_DSP + coth(λ T_SSP)/λ], λ = √(g/z0): A + B K is
            nilpotent, a pre-impact error is gone after two steps; the LQR weights unused).
        lqr_q: Diagonal of the LQR state weight for (p, v).
        lqr_r: LQR input weight.
        step_x_max: Bound on the sagittal step length |u_x| [m].
        step_y_min: Smallest outward lateral step (leg-collision clamp) [m].
        step_y_max: Largest outward lateral step [m].
        speed_gain_rate: Per-step adaptation rate of the sagittal speed gain g on the relative
            speed error (v_d − v)/v_d; the orbit velocity is (1 + g) v_d (§5.12) [-].
        lateral_speed_gain_rate: The same for the lateral speed, averaged over two steps [-].
        speed_gain_max: Clamp on |g| [-].
        speed_gain_min_command: Smallest |v_d| at which g adapts [m/s].
    """

    z0: float = 0.85
    t_ssp: float = 0.35
    t_dsp: float = 0.0
    step_width: float = 0.27
    stepping_gain: SteppingGain = "lqr"
    lqr_q: tuple[float, float] = (1.0, 0.5)
    lqr_r: float = 4.0
    step_x_max: float = 0.6
    step_y_min: float = 0.10
    step_y_max: float = 0.60
    speed_gain_rate: float = 0.25
    lateral_speed_gain_rate: float = 0.0
    speed_gain_max: float = 0.5
    speed_gain_min_command: float = 0.1

    def __post_init__(self) -> None:
        if self.stepping_gain not in STEPPING_GAINS:
            raise ValueError(f"controller.hlip.stepping_gain must be one of "
                             f"{', '.join(repr(g) for g in STEPPING_GAINS)}, "
                             f"got {self.stepping_gain!r}")
        _check_ranges("hlip", self, _HLIP_RANGES)
        if not 0.0 <= self.step_y_min < self.step_y_max:
            raise ValueError("controller.hlip.step_y_min must satisfy 0 <= step_y_min < step_y_max")


@dataclass(frozen=True)
class SwingConfig:
    """Swing-foot trajectory.

    Attributes:
        apex_height: Peak swing-foot clearance [m].
        strike_depth: Target depth below the ground at the end of the step, so the foot strikes [m].
        early_touchdown_phase: Phase after which a floor touch of the swing foot ends the step.
        late_touchdown_phase: Phase at which the step ends even without a touch; above 1 the
            foot keeps descending until it lands (measured: 1.3 made walking at 0.3 and
            0.5 m/s fall sooner, the longer steps let the pendulum run away).
    """

    apex_height: float = 0.20
    strike_depth: float = 0.01
    early_touchdown_phase: float = 0.5
    late_touchdown_phase: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.early_touchdown_phase < 1.0 <= self.late_touchdown_phase:
            raise ValueError("controller.swing needs 0 < early_touchdown_phase < 1 <= "
                             "late_touchdown_phase")
        _check_ranges("swing", self, _SWING_RANGES)


@dataclass(frozen=True)
class GainsConfig:
    """Joint PD gains per leg, joint side, order [hip roll, hip yaw, hip pitch, knee, toe].

    Units: kp in N·m/rad, kd in N·m·s/rad.
    """

    stance_kp: tuple[float, ...] = (800.0, 300.0, 800.0, 800.0, 0.0)
    stance_kd: tuple[float, ...] = (25.0, 8.0, 25.0, 25.0, 0.0)
    swing_kp: tuple[float, ...] = (1500.0, 400.0, 1500.0, 1500.0, 60.0)
    swing_kd: tuple[float, ...] = (60.0, 10.0, 60.0, 60.0, 3.0)
    double_kp: tuple[float, ...] = (400.0, 300.0, 500.0, 500.0, 300.0)
    double_kd: tuple[float, ...] = (10.0, 8.0, 10.0, 10.0, 5.0)

    def __post_init__(self) -> None:
        for key in _GAINS_RANGES:
            if len(getattr(self, key)) != 5:
                raise ValueError(f"controller.gains.{key} must be 5 numbers, one per joint")
        _check_ranges("gains", self, _GAINS_RANGES)


@dataclass(frozen=True)
class TaskConfig:
    """Task-space feedback of the projection IK.

    The IK error fed to the joint PD is e + T_d (ξ̇ᵈ − ξ̇) on the COM height and pelvis
    orientation rows: the joint-side damping cannot see motion of the springs, so without it
    the body bounces on the stance leg's springs.

    Attributes:
        com_height_damping_time: T_d of the COM-height row [s].
        pelvis_damping_time: T_d of the pelvis-orientation rows [s].
    """

    com_height_damping_time: float = 0.05
    pelvis_damping_time: float = 0.03

    def __post_init__(self) -> None:
        _check_ranges("task", self, _TASK_RANGES)


@dataclass(frozen=True)
class NavigationConfig:
    """Goal navigation: spline reference and the P law v_d = k_p (p_ref - p).

    Attributes:
        kp: Position gain of the velocity command [1/s].
        speed_max: Sagittal speed limit [m/s].
        lateral_speed_max: Lateral speed limit [m/s].
        backward_speed_max: Limit on walking backward [m/s]: the gait walks backward poorly
            (a 0.42 m/s retreat threw the robot over, §5.24).
        ref_speed: Nominal speed of the spline reference [m/s].
        accel_max: Rate limit on the desired velocity [m/s²]: a step command (a far goal,
            or a push of the reference) ramps instead of jumping.
        goal_tolerance: Distance at which the goal counts as reached [m].
        stand: At rest (goal reached, or no route) stand in double support (off: steps in place).
        turn: Face the way the goal path goes, then the goal's ``goal_yaw`` (off: keep the
            start heading); only without the safety planner (``safewalk.behaviour.heading``).
        turn_step_max: Largest turn of the heading per step [rad].
        turn_in_place: A heading farther than this from the one to face is turned to in place,
            before walking [rad].
        turn_min_distance: A goal nearer than this to the start keeps the start heading [m].
    """

    kp: float = 1.0
    speed_max: float = 0.5
    lateral_speed_max: float = 0.2
    backward_speed_max: float = 0.2
    ref_speed: float = 0.3
    accel_max: float = 0.3
    goal_tolerance: float = 0.10
    stand: bool = False
    turn: bool = True
    turn_step_max: float = 0.25
    turn_in_place: float = 0.6
    turn_min_distance: float = 0.5

    def __post_init__(self) -> None:
        _check_ranges("navigation", self, _NAVIGATION_RANGES)


@dataclass(frozen=True)
class RatesConfig:
    """Loop rates.

    Attributes:
        pd_hz: Joint PD rate [Hz]; equals the simulation rate 1/timestep.
        planner_hz: Control-tick rate [Hz]: stepping, swing, IK and gravity feed-forward;
            must divide pd_hz. 500 Hz costs half of 1 kHz and walks as well (design.md §5.9).
        behaviour_hz: Behaviour rate [Hz]: box perception, probing, navigation and the
            safety planner's reference, the command held in between (interaction sensing
            runs at planner_hz in kicks); must divide planner_hz. 250 Hz (design.md §5.9).
    """

    pd_hz: float = 2000.0
    planner_hz: float = 500.0
    behaviour_hz: float = 250.0

    def __post_init__(self) -> None:
        _check_ranges("rates", self, _RATES_RANGES)
        _require_divides("rates.planner_hz", self.planner_hz, "rates.pd_hz", self.pd_hz)
        _require_divides("rates.behaviour_hz", self.behaviour_hz, "rates.planner_hz",
                         self.planner_hz)


@dataclass(frozen=True)
class FootholdConfig:
    """Contact-aware stepping near the boxes (``safewalk.gait.footholds``).

    Only for ``cbf`` and ``cbf-dob``, after probing. On by default as a speed cap: the plan
    slows before the feet meet a box, stops at one it may not push and pushes the others at
    ``push_speed`` (docs/design.md §5.14, §5.19). The pokes stop falls but push too slowly.

    Attributes:
        enabled: Turn the stage on.
        slow_horizon: The safety planner's speed along the heading is capped within this
            distance of a box ahead of the planned foot lanes [m]; 0 turns the cap off.
        slow_gain: The cap's gain k in v ≤ k (d + stop_depth), d the lane's clear path [1/s].
        stop_depth: How far into a box's grown footprint the lanes may reach before the plan
            stops [m]; 0 stops it at the face (a box that may be pushed: ``push_speed``).
        push_speed: Where the box ending a lane may be pushed, the cap never falls below this:
            the walking feet push it at this speed along the heading [m/s]; 0: no floor.
        min_overlap: A foot lane counts as blocked by a box the feet may not push only when
            the foot would overlap its face by this much; a brush of its side is left [m].
        push_overlap: The same for a box they may push; negative: a foot passing that near its
            side counts, since the gait sways the feet a few cm off the lanes (§5.19) [m].
        push_pokes: Push a box the plan has stopped at (any but the first in the barrier
            order) with pokes of the foot in its lane, the probe's kick aimed ``push_depth``
            past the near face.
        poke_trigger: Clear path of a lane below which a poke is made [m].
        poke_interval_steps: Steps between the end of one poke and the next [-].
        push_depth: How far past the near face a poke aims the foot centre [m]; with
            ``clip_landing``, how far past the entry of a pushable box's grown footprint a
            landing point may go.
        model_push: While the swing foot touches a pushable box, its slide force μ m̂ g
            (declared μ, estimated mass) acts against the walk in the H-LIP's pre-impact
            prediction (``hlip.predict_preimpact_forced``).
        push_force_gain: κ on that force [-].
        contact_tolerance: How far short of touching the foot already counts as pushing [m].
        clip_landing: Also move every landing point out of the boxes' grown footprints
            (measured harmful, §5.14: a step cut short leaves the COM ahead of the foot).
        clearance: Gap a foot keeps from a box in the grown footprints [m].
    """

    enabled: bool = True
    slow_horizon: float = 0.6
    slow_gain: float = 1.0
    stop_depth: float = 0.0
    push_speed: float = 0.15
    min_overlap: float = 0.04
    push_overlap: float = -0.03
    push_pokes: bool = False
    poke_trigger: float = 0.05
    poke_interval_steps: int = 2
    push_depth: float = 0.06
    model_push: bool = True
    push_force_gain: float = 1.0
    contact_tolerance: float = 0.02
    clip_landing: bool = False
    clearance: float = 0.03

    def __post_init__(self) -> None:
        _check_ranges("footholds", self, _FOOTHOLD_RANGES)


@dataclass(frozen=True)
class RouteConfig:
    """Detours round the boxes not to push (``safewalk.behaviour.detour``, ``safety.route``).

    For the methods with the safety planner, after probing: the detour takes over the
    planner's reference when the way is shut or the planner stalls (module docstring there).

    Attributes:
        enabled: Turn detours on.
        stall_speed: Planner speed below which it counts as stopped [m/s].
        stall_time_s: How long it must stay stopped to count as stalled [s].
        replan_hz: Route check and replanning rate [Hz].
        clearance: Gap the route keeps outside each box's keep-out disk (the planner's
            barrier zero level) [m]; the CBF filter guards the keep-out itself.
        sides: Sides of the polygon circumscribing each grown keep-out [-].
        hysteresis: A new route replaces the one being followed only when it is shorter by
            this much [m] (so a symmetric layout does not flip the detour's side).
    """

    enabled: bool = True
    stall_speed: float = 0.03
    stall_time_s: float = 2.0
    replan_hz: float = 2.0
    clearance: float = 0.15
    sides: int = 12
    hysteresis: float = 0.3

    def __post_init__(self) -> None:
        _check_ranges("route", self, _ROUTE_RANGES)


@dataclass(frozen=True)
class ProbeConfig:
    """Probing of unknown boxes (``safewalk.behaviour.probe``).

    Attributes:
        enabled: Kick each box once before heading to the goal (the estimation methods).
        standoff: Distance from the near face to the kicking foot's centre at the standoff [m]:
            room for the braking steps and the kick (0.12 m fell in 11 of 30 draws, §5.24).
        kick_depth: How far past the near face the kick aims the foot centre [m].
        max_reach: Cap on the poke's forward reach from the lifting foot [m]: the standoff plus
            a few cm (a longer, faster poke throws the body forward: 0.29 m from a 0.12 m
            standoff walked the robot into the boxes).
        kick_apex_height: Swing-curve height parameter of the kicking step (lower than a
            normal step, so the foot meets the face low) [m].
        position_tolerance: Standoff position error at which the robot counts as there [m].
        dwell_steps: Steps to spend at the standoff before kicking (the gait settles) [-].
        settle_steps: Steps in place after the kick while the box comes to rest [-].
        foot_offset: Lateral offset of a foot from the pelvis in the nominal gait [m].
        transit_backoff: While the lateral offset to a standoff exceeds
            ``transit_lateral_tolerance``, the robot heads for a point this far behind it
            (sideways stepping drifts forward; measured: 0.2 m over 1 s into the boxes) [m].
        transit_lateral_tolerance: Lateral offset below which it heads for the standoff [m].
        retreat: While the kicked box settles, the robot steps this far back from the
            standoff, so its feet leave the face (§5.24) [m].
        return_to_start: After the last box, walk back to where probing started before
            heading for the goal (the safety planner then starts outside every margin, §5.24).
        max_pokes: Pokes per box at most; a box whose mass is still unknown after a poke (it
            did not slide) is poked again [-] (a second, longer poke threw the robot, §5.24).
        repoke_reach_gain: Each further poke's reach cap is max_reach (1 + gain · pokes) [-].
        approach_max_steps: Steps an approach may take before its box is abandoned unprobed
            (mass unknown: held hard) [-] (§5.24).
    """

    enabled: bool = False
    standoff: float = 0.20
    kick_depth: float = 0.06
    max_reach: float = 0.22
    kick_apex_height: float = 0.12
    position_tolerance: float = 0.08
    dwell_steps: int = 4
    settle_steps: int = 4
    foot_offset: float = 0.135
    transit_backoff: float = 0.25
    transit_lateral_tolerance: float = 0.10
    retreat: float = 0.15
    return_to_start: bool = True
    max_pokes: int = 1
    repoke_reach_gain: float = 0.33
    approach_max_steps: int = 30

    def __post_init__(self) -> None:
        _check_ranges("probe", self, _PROBE_RANGES)


@dataclass(frozen=True)
class EstimationConfig:
    """Interaction-force and mass estimation (``safewalk.estimation.online``).

    Attributes:
        gamma: Blend of the paper's force estimate, f̂ = γ f_cm + (1 − γ) f_imp [-]; 0.3 is
            the median best fit over 20 random probing runs (range 0.15–0.45,
            ``benchmarks/estimation_sweep.py``).
        force_scale: Calibration factor on the force the mass estimators use, found with known
            boxes by ``python benchmarks/calibrate_force.py`` (``docs/design.md`` §3: a force
            bias passes straight into the mass) [-].
    """

    gamma: float = 0.3
    force_scale: float = 1.263

    def __post_init__(self) -> None:
        _check_ranges("estimation", self, _ESTIMATION_RANGES)


@dataclass(frozen=True)
class SafetyConfig:
    """The CBF safety planner (``safewalk.safety.planner``), used by the ``cbf`` methods.

    Attributes:
        filter: A name in ``safewalk.safety.filters.FILTERS``: ``"paper"`` (the paper's
            hierarchical QP as printed), ``"lexicographic"`` (strict priorities, one level per
            obstacle) or ``"hard"`` (every CBF hard).
        rate_hz: Planner rate [Hz]; must divide ``rates.behaviour_hz``. 250 Hz: the walking
            speed limit (``navigation.speed_max``, 0.5 m/s) moves the plan at most 2 mm per
            4 ms tick, small beside the 4.7 cm tracking margin the barriers carry.
        k1: First exponential-CBF gain, ψ = ḣ + k₁h [1/s].
        k2: Second exponential-CBF gain, ψ̇ + k₂ψ ≥ 0 [1/s].
        weight: W of the paper's filter, the weight of the secondary relaxation δ² [1/m²].
        accel_max: Bound |u_j| on the planner's acceleration per axis [m/s²].
        velocity_gain: u^d = k_v (v^d − φ̇), v^d from the goal reference [1/s].
        tracking_gain: The robot's velocity command is φ̇ + k_t (φ − p), p its pelvis [1/s].
        max_lead: Distance from the pelvis at which the planner stops advancing: v^d is
            scaled by max(0, 1 − ‖φ − p‖ / max_lead), so φ waits for a robot held back (by a
            box it pushes) instead of running ahead of it [m].
        extent: How far the robot's legs and feet reach horizontally from the pelvis point
            at box height, d [m]. With ζ_i = (r_i + d)² − r_i², h_i ≥ 0 at the true pelvis
            means no part of the robot touches box i (the runner's ``min_h``).
        tracking_margin: How far the true pelvis strays from the planner state, e [m]. The
            planner's barriers use ζ_i = (r_i + d + e)² − r_i², so that h_i ≥ 0 for the
            planner keeps the real robot clear. Both d and e are found from data by
            ``safewalk margin``.
        k_brake: Gain of the brake fallback u = −k_brake φ̇ when the primary is infeasible [1/s].
        priority: Obstacle names, highest priority first, to use instead of the order learnt
            from the mass estimates (an ablation with known masses); empty: learnt. When set,
            it must name every obstacle once.
        push_capability_n: The largest slide force μ m̂ g (declared μ, estimated mass) of a
            box the robot tries to push [N]: a box beyond it, or one whose mass is unknown
            after probing, joins the primary (hard) level, so the plan stops in front of it
            rather than walking the feet into it. A value above every box's (1e9) lets every
            box of known mass below the primary be pushed, as in the paper (an unknown one
            is still held hard). Measured on 20 draws of the paper scenario (seed 0, ``cbf``):
            every draw reached was one whose lighter box slides at ≤ 35 N, and the falls at
            the lighter box were at 43–72 N, hence 40 N.
        push_sigmas: z of the decision: a box is pushed only if F̂ + z σ_F ≤ the capability,
            σ_F = μ σ_m g the estimate's standard uncertainty; one without an uncertainty is
            held hard. 0 decides on the estimate alone. Measured (seed 0, 20 draws): the one
            fall left pushed a 22 kg box estimated at 39 ± 32 N.
    """

    filter: str = "paper"
    rate_hz: float = 250.0
    k1: float = 1.0
    k2: float = 2.0
    weight: float = 1.0
    accel_max: float = 0.5
    velocity_gain: float = 2.0
    tracking_gain: float = 1.0
    max_lead: float = 0.3
    extent: float = 0.233
    tracking_margin: float = 0.047
    k_brake: float = 2.0
    priority: tuple[str, ...] = ()
    push_capability_n: float = 40.0
    push_sigmas: float = 1.0

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"controller.safety.filter must be one of "
                             f"{', '.join(repr(f) for f in FILTERS)}, got {self.filter!r}")
        _check_ranges("safety", self, _SAFETY_RANGES)


DobKind = Literal["off", "paper", "state"]
DOB_KINDS: tuple[DobKind, ...] = get_args(DobKind)
DobHold = Literal["velocity", "speed"]
"""What the state DOB's correction keeps (``DobConfig.hold``)."""
DOB_HOLDS: tuple[DobHold, ...] = get_args(DobHold)
DobStepInput = Literal["measured", "commanded"]
DOB_STEP_INPUTS: tuple[DobStepInput, ...] = get_args(DobStepInput)


@dataclass(frozen=True)
class DobConfig:
    """Disturbance observer on the H-LIP stepping law (``safewalk.gait.dob``).

    Only the ``cbf-dob`` method runs an observer; ``baseline`` and ``cbf`` step with the plain
    H-LIP law whatever ``kind`` says, and ``kind = "off"`` turns ``cbf-dob`` into ``cbf`` (an
    ablation). The controller runs one observer per plane (sagittal, lateral) in the heading
    frame, updated at every touchdown. Measured at 0.3 m/s on flat ground (``walk``, 15 s): with
    the measured step input every kind lowers the walking speed to about 0.23 m/s, the speed
    gain then sitting at ``hlip.speed_gain_max``.

    Attributes:
        kind: ``"paper"`` (the paper's DOB on the pre-impact velocity, ``VelocityDob``),
            ``"state"`` (state-space estimator with orbit shift, ``StateDob``) or ``"off"``.
        cutoff_hz: Q-filter cutoff of each first-order section [Hz]; in (0, 1/(2T)) with the
            step period T = ``hlip.t_ssp`` + ``hlip.t_dsp`` (checked while a kind is set).
            0.4 Hz keeps the state DOB's loop stable for z0 and T_SSP within ±35 % of nominal
            (``python -m safewalk.analysis.dob_stability``), rejecting a constant disturbance
            to 10 % in about 6 steps.
        order: Q-filter order n >= 1 [-] (the relative degree of the step-to-step plant).
        hold: For ``"state"``: ``"velocity"`` (the step cancels the matched part, the
            pre-impact velocity is kept) or ``"speed"`` (the mean step is kept, the whole
            estimate shifts the target orbit); unused by ``"paper"``.
        step_input: The step u_{k−1} the observers are fed with the state x_k: ``"measured"``
            (the realised ankle-to-ankle step: a foot that lands off target is no disturbance,
            the estimate holds what acts on the COM) or ``"commanded"`` (the law's last
            command of that swing, after the clamps: landing errors, e.g. a foot stopped by
            a box, count as a matched disturbance, as for a DOB on the plant input). With
            ``"commanded"`` the paper's DOB walked into a box on ``paper`` (10 falls in 10).
        contact_reach: With the box-contact stage, the correction acts only near a box (pelvis
            within this [m], ``stepping.CorrectionGate``); 0, or no stage: always (design §5.16).
        max_correction: Bound on each plane's correction |Δu| [m] (design §5.22).
    """

    kind: DobKind = "state"
    cutoff_hz: float = 0.4
    order: int = 2
    hold: DobHold = "velocity"
    step_input: DobStepInput = "measured"
    contact_reach: float = 0.0
    max_correction: float = 0.02

    def __post_init__(self) -> None:
        for key, allowed in (("kind", DOB_KINDS), ("hold", DOB_HOLDS),
                             ("step_input", DOB_STEP_INPUTS)):
            if getattr(self, key) not in allowed:
                raise ValueError(f"controller.dob.{key} must be one of "
                                 f"{', '.join(repr(k) for k in allowed)}, "
                                 f"got {getattr(self, key)!r}")
        if isinstance(self.order, bool) or not isinstance(self.order, int):
            raise ValueError(f"controller.dob.order must be an integer, got {self.order!r}")
        _check_ranges("dob", self, _DOB_RANGES)


@dataclass(frozen=True)
class ControllerConfig:
    """All controller parameters (the scenario's ``[controller]`` table)."""

    hlip: HlipConfig = field(default_factory=HlipConfig)
    swing: SwingConfig = field(default_factory=SwingConfig)
    gains: GainsConfig = field(default_factory=GainsConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    rates: RatesConfig = field(default_factory=RatesConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    dob: DobConfig = field(default_factory=DobConfig)
    footholds: FootholdConfig = field(default_factory=FootholdConfig)
    route: RouteConfig = field(default_factory=RouteConfig)

    def __post_init__(self) -> None:
        _require_divides("safety.rate_hz", self.safety.rate_hz, "rates.behaviour_hz",
                         self.rates.behaviour_hz)
        # The Q-filter runs once per step: a cutoff at or above the step-rate Nyquist frequency
        # 1/(2T) has no meaning (``docs/design.md`` §4.5).
        period = self.hlip.t_ssp + self.hlip.t_dsp
        if self.dob.kind != "off" and not self.dob.cutoff_hz < 0.5 / period:
            raise ValueError(
                f"controller.dob.cutoff_hz must be below the step-rate Nyquist frequency "
                f"1/(2T) = {0.5 / period:.3g} Hz (T = controller.hlip.t_ssp + t_dsp = "
                f"{period:.3g} s), got {self.dob.cutoff_hz!r}")
