"""The gait's clock: the starting shift, step timing, touchdown, stance switch and swing path.

The robot starts standing in double support. A shift moves the COM onto the first stance
foot's mid-stance point of the in-place P2 orbit (−(W/2)/cosh(λT_SSP/2) from it) over
``SHIFT_DURATION``; then it walks in single support (T_DSP = 0 by default) from a half-length
first step (``docs/design.md`` §5.5). A step ends at touchdown of the swing foot once past
``swing.early_touchdown_phase`` (a touch right after lift-off, or at the start of the first,
half-length step, is the foot still being down), or at ``swing.late_touchdown_phase`` without
one. The swing foot follows ``SwingTrajectory`` to the landing point the stepping law chooses,
re-targeted every tick; a probing kick superimposes an out-and-back poke on one swing.

At rest (the goal reached) the gait stands: at a touchdown with the feet side by side it stays
in double support and the COM settles over the middle of the feet in ``STAND_SETTLE_S`` (a
cubic from the COM's position and velocity then), the centre of pressure placed by the feet's
loads (``left_share``). It steps again when pushed, or when it has somewhere to go
(``step_out``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from safewalk.biped import RIGHT
from safewalk.config import SwingConfig
from safewalk.gait.hlip import HlipModel, mid_stance_offset
from safewalk.gait.swing import SwingTrajectory, poke_profile
from safewalk.geometry import HeadingFrame

SHIFT_DURATION = 0.6
"""Duration of the initial double-support COM shift [s]."""
POKE_WINDOW = (0.15, 1.0)
"""Swing phases between which a probing poke leaves and rejoins the swing path."""
STAND_SETTLE_S = 0.8
"""Duration of the COM's settling over the middle of the feet when the gait stops [s]."""
STAND_DCM_GAIN = 1.0
"""Gain k of the standing robot's capture-point law (``left_share``) [-]."""
STAND_ENTRY_SPEED = 0.4
"""Largest horizontal COM speed at a touchdown from which the gait stops [m/s] (stepping in
place the COM sways at 0.2–0.3 m/s then; the capture point must also lie within the feet)."""
STAND_ENTRY_MARGIN = 0.05
"""How far inside the feet's support the capture point must lie for the gait to stop [m]
(stepping in place it lies 8–9 cm inside at a touchdown)."""
STAND_STAGGER_MAX = 0.06
"""Largest sagittal offset of the feet from which the gait stops [m]: the two feet's centre of
pressure lies on the segment between them, which must run across the heading to hold the COM
sideways (a line foot bears no moment about its sole)."""
STEP_OUT_SPEED = 0.15
"""COM speed above which a settled standing robot steps: it was pushed [m/s]."""


class KickRequest(NamedTuple):
    """A probing kick: the next swing of ``leg`` pokes through ``target``.

    Attributes:
        leg: The kicking leg (0 left, 1 right).
        target: Where the foot point should reach, world x, y (2,) [m].
        reach_cap: Largest forward reach of the poke from the lifting foot [m].
        apex_height: Swing-curve height parameter of the kicking step [m].
    """

    leg: int
    target: NDArray[np.float64]
    reach_cap: float
    apex_height: float


class ShiftReference(NamedTuple):
    """The COM reference of the starting shift.

    Attributes:
        com: COM position, world (3,) [m].
        com_velocity: COM velocity, world (3,) [m/s].
        done: Whether the shift ends with this tick.
    """

    com: NDArray[np.float64]
    com_velocity: NDArray[np.float64]
    done: bool


class SwingReference(NamedTuple):
    """Where the swing foot's tracked point should be this tick.

    Attributes:
        swing: The swing leg.
        position: World (3,) [m].
        velocity: World (3,) [m/s].
    """

    swing: int
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]


@dataclass
class GaitState:
    """Where the gait is.

    Attributes:
        mode: ``"shift"`` (double support before walking), ``"walk"`` (single support) or
            ``"stand"`` (double support at rest).
        stance: Stance leg (0 left, 1 right) in single support.
        step_time: Time since the start of the current step [s].
        step_count: Number of completed steps.
        swing_target: Current landing target of the swing foot's tracked point, world x, y [m].
        last_step: Last realised pivot-to-pivot step (x, y) in the heading frame [m].
        last_pivot: The pivot of the stance foot that landed last, world x, y [m].
    """

    mode: str = "shift"
    stance: int = RIGHT
    step_time: float = 0.0
    step_count: int = 0
    swing_target: NDArray[np.float64] | None = None
    last_step: NDArray[np.float64] | None = None
    last_pivot: NDArray[np.float64] | None = None

    @property
    def swing(self) -> int:
        """The swing leg."""
        return 1 - self.stance


def capture_point(com: NDArray[np.float64], com_velocity: NDArray[np.float64],
                  lam: float) -> NDArray[np.float64]:
    """The LIP's capture point ξ = c + ċ / λ, world x, y [m].

    Args:
        com: COM position c, world (≥ 2) [m].
        com_velocity: COM velocity ċ, world (≥ 2) [m/s].
        lam: λ = √(g / z0) of the H-LIP [1/s].
    """
    return com[:2] + com_velocity[:2] / lam


def support_excess(frame: HeadingFrame, capture_point: NDArray[np.float64],
                   pivots: NDArray[np.float64], sole_reach: float) -> float:
    """How far the capture point lies outside the support of two feet down [m], < 0 inside.

    The support is the band, in the heading frame, between the feet's lateral positions and
    along the heading from the rear pivot − ``sole_reach`` to the front pivot + ``sole_reach``
    (a line foot bears load along its sole, not across it). Returns the larger of the two
    excesses.

    Args:
        frame: The heading frame.
        capture_point: ξ = c + ċ / λ, world x, y [m].
        pivots: Both feet's pivots, world (2, ≥ 2) [m].
        sole_reach: How far along the heading a foot bears load from its pivot [m].
    """
    xi = frame.local(float(capture_point[0]), float(capture_point[1]))
    left = frame.local(float(pivots[0][0]), float(pivots[0][1]))
    right = frame.local(float(pivots[1][0]), float(pivots[1][1]))
    lateral = max(min(left[1], right[1]) - xi[1], xi[1] - max(left[1], right[1]))
    sagittal = max(min(left[0], right[0]) - sole_reach - xi[0],
                   xi[0] - max(left[0], right[0]) - sole_reach)
    return max(lateral, sagittal)


def left_share(capture_point: NDArray[np.float64], capture_reference: NDArray[np.float64],
               pivots: NDArray[np.float64], gain: float, limits: tuple[float, float] = (0.1, 0.9)
               ) -> float:
    """The left foot's share α of the weight that puts the centre of pressure where it must be.

    The capture point ξ of the LIP diverges from the centre of pressure p, ξ̇ = λ (ξ − p), so
    p* = ξ + k (ξ − ξ_ref) drives ξ to a still ξ_ref at the rate λ k (a DCM tracking law). Two feet
    place p on the segment between their pivots, p = α p_L + (1 − α) p_R: α is p*'s projection
    onto it, clipped to ``limits`` (neither foot unloaded).

    Args:
        capture_point: ξ, world x, y [m].
        capture_reference: ξ_ref, world x, y [m].
        pivots: The feet's pivots (left, right), world (2, ≥ 2) [m].
        gain: k [-].
        limits: Smallest and largest α.
    """
    target = capture_point + gain * (capture_point - capture_reference)
    left, right = pivots[0][:2], pivots[1][:2]
    axis = left - right
    length_sq = float(axis @ axis)
    if length_sq < 1e-12:
        return 0.5
    share = float((target - right) @ axis) / length_sq
    return min(max(share, limits[0]), limits[1])


class GaitScheduler:
    """Shift, step timing, touchdown, stance switch and the swing trajectory.

    Args:
        model: The H-LIP of the gait (T_SSP, λ).
        step_width: Nominal step width W of the P2 orbit [m].
        z0: COM height above the floor to shift to [m].
        swing: Swing-foot trajectory and touchdown parameters.
        ground_height: Height of the floor [m].
        foot_height: Height of the tracked foot point above the floor at rest [m].
    """

    def __init__(self, model: HlipModel, step_width: float, z0: float, swing: SwingConfig,
                 ground_height: float, foot_height: float) -> None:
        self.model = model
        self.step_width = step_width
        self.z0 = z0
        self.swing_config = swing
        self.ground_height = ground_height
        self.foot_height = foot_height
        self.state = GaitState()
        self._trajectory: SwingTrajectory | None = None
        self._lifted = False
        self._shift_from = np.zeros(3)
        self._shift_to = np.zeros(3)
        self._shift_start = 0.0
        self._stand_velocity = np.zeros(3)
        self._kick_step: int | None = None  # step count of the swing that is the kick
        self._poke_reach = np.zeros(2)

    def reset(self, t: float, frame: HeadingFrame, com: NDArray[np.float64],
              pivots: NDArray[np.float64]) -> None:
        """Start the shift at time ``t`` from the standing COM ``com`` (pivots (2, ≥2))."""
        self.state = GaitState(last_step=np.zeros(2))
        stance = self.state.stance
        self._shift_from = com.copy()
        # Mid-stance of the first stance on the in-place P2 orbit (the function gives the left
        # stance's offset; the right stance's is its mirror). Sagittal offset zero.
        p_mid = mid_stance_offset(self.model, self.step_width)
        if stance == RIGHT:
            p_mid = -p_mid
        offset = frame.to_world(np.array([0.0, float(p_mid)]))
        pivot = pivots[stance]
        self._shift_to = np.array([pivot[0] + offset[0], pivot[1] + offset[1],
                                   self.ground_height + self.z0])
        self._shift_start = t

    @property
    def walk_start_time(self) -> float:
        """When the shift ends and walking begins [s]."""
        return self._shift_start + SHIFT_DURATION

    def shift_reference(self, t: float) -> ShiftReference:
        """COM reference of the shift at time ``t``: a smoothstep from the start to the target."""
        s = min((t - self._shift_start) / SHIFT_DURATION, 1.0)
        blend = 3 * s * s - 2 * s * s * s
        blend_rate = (6 * s - 6 * s * s) / SHIFT_DURATION if s < 1.0 else 0.0
        com = self._shift_from + (self._shift_to - self._shift_from) * blend
        com_velocity = (self._shift_to - self._shift_from) * blend_rate
        return ShiftReference(com, com_velocity, s >= 1.0)

    def begin_stand(self, t: float, com: NDArray[np.float64],
                    com_velocity: NDArray[np.float64], pivots: NDArray[np.float64]) -> None:
        """Both feet down at time ``t``: stand, the COM settling over the middle of the feet.

        Args:
            t: Time [s].
            com: COM position, world (3,) [m].
            com_velocity: COM velocity, world (3,) [m/s].
            pivots: Both feet's pivots, world (2, ≥ 2) [m].
        """
        self.state.mode = "stand"
        self._shift_from = com.copy()
        self._stand_velocity = com_velocity.copy()
        middle = 0.5 * (pivots[0][:2] + pivots[1][:2])
        self._shift_to = np.array([middle[0], middle[1], self.ground_height + self.z0])
        self._shift_start = t

    def stand_reference(self, t: float) -> ShiftReference:
        """COM reference while standing: the cubic from the COM's state at the stop to rest.

        p(s) = h₀₀ p₀ + h₁₀ T v₀ + h₀₁ p₁ (cubic Hermite, s = (t − t₀)/T, T =
        ``STAND_SETTLE_S``), then p₁; ``done`` once settled.
        """
        duration = STAND_SETTLE_S
        s = min(max((t - self._shift_start) / duration, 0.0), 1.0)
        h00, h10, h01 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, 3 * s**2 - 2 * s**3
        d00, d10, d01 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, 6 * s - 6 * s**2
        p0, v0, p1 = self._shift_from, self._stand_velocity, self._shift_to
        if s >= 1.0:
            return ShiftReference(p1.copy(), np.zeros(3), True)
        com = h00 * p0 + h10 * duration * v0 + h01 * p1
        com_velocity = (d00 * p0 + d01 * p1) / duration + d10 * v0
        return ShiftReference(com, com_velocity, False)

    def step_out(self, swing: int, half: bool) -> None:
        """Standing, the robot must step: a step of ``swing`` from double support.

        Args:
            swing: The stepping leg.
            half: A half-length step (as after the starting shift), for a push with little
                sideways motion: the COM lies between the feet, half a step width from the
                stance, and falls toward the swing side for as long as the swing lasts.
                Else a full step: the COM moves toward the stance, as on the gait's orbit.
        """
        self.state.mode = "walk"
        self.state.stance = 1 - swing
        self.state.step_time = 0.5 * self.model.t_ssp if half else 0.0

    def begin_walk(self) -> None:
        """The shift ended at mid-stance of the orbit: the first step is a half step."""
        self.state.mode = "walk"
        self.state.step_time = 0.5 * self.model.t_ssp

    def advance(self, dt: float, swing_touching: bool) -> bool:
        """Advance the step clock by ``dt`` [s]; whether the step ends now (touchdown)."""
        state, swing_cfg = self.state, self.swing_config
        state.step_time += dt
        phase = state.step_time / self.model.t_ssp
        self._lifted |= not swing_touching
        return phase >= swing_cfg.late_touchdown_phase or (
            self._lifted and swing_touching and phase > swing_cfg.early_touchdown_phase)

    def switch_stance(self, realised_step: NDArray[np.float64],
                      new_pivot: NDArray[np.float64]) -> bool:
        """The swing foot landed: it becomes the stance; whether the kick swing just ended.

        Args:
            realised_step: The realised pivot-to-pivot step, heading frame (2,) [m].
            new_pivot: The landed foot's pivot, world (≥ 2,) [m].
        """
        state = self.state
        state.last_step = realised_step
        state.last_pivot = np.array(new_pivot[:2], float)
        kicked = self._kick_step is not None and self._kick_step == state.step_count
        if kicked:
            self._kick_step = None
        state.stance = 1 - state.stance
        state.step_time = 0.0
        state.step_count += 1
        return kicked

    def start_swing(self, frame: HeadingFrame, foot_start: NDArray[np.float64],
                    kick: KickRequest | None) -> None:
        """Begin the swing of the current swing leg from ``foot_start`` (world (3,) [m]).

        With a kick request for this leg at the start of a full step (not the first, half
        step) the swing becomes the kick: a lower curve and a poke reaching from the lifting
        foot toward the kick target along the heading, at most ``reach_cap`` (the lateral
        placement is left to the stepping law).
        """
        state = self.state
        swing = state.swing
        if not (kick is not None and kick.leg == swing and self._kick_step is None
                and state.mode == "walk" and state.step_time == 0.0):
            kick = None  # not this swing's
        if kick is not None:
            self._kick_step = state.step_count
            forward = np.array([frame.cos, frame.sin])
            reach = float(forward @ (kick.target - foot_start[:2]))
            self._poke_reach = forward * min(max(reach, 0.0), kick.reach_cap)
        self._trajectory = SwingTrajectory(
            start=foot_start.copy(),
            apex_height=kick.apex_height if kick is not None else self.swing_config.apex_height,
            strike_depth=self.swing_config.strike_depth,
            ground_z=self.ground_height + self.foot_height,
        )
        self._lifted = False

    @property
    def kicking(self) -> bool:
        """Whether the current swing is a kick (a poke superimposed on it)."""
        return self._kick_step is not None and self._kick_step == self.state.step_count

    @property
    def swing_start(self) -> NDArray[np.float64]:
        """The current swing's lift-off point, world (3,) [m] (read-only)."""
        assert self._trajectory is not None  # start_swing() came first
        return self._trajectory.start

    def swing_reference(self, frame: HeadingFrame, pivot: NDArray[np.float64],
                        step: tuple[float, float],
                        pivot_to_point: NDArray[np.float64]) -> SwingReference:
        """The swing foot's reference this tick, landing where the stepping law says.

        Args:
            frame: The heading frame.
            pivot: Stance pivot, world (≥ 2,) [m].
            step: Step from the stance pivot, heading frame (x, y) [m].
            pivot_to_point: Pivot-to-tracked-point offset of the swing foot, heading frame
                (2,) [m]: steps are planned for the pivot, tracked at the foot point.

        Returns:
            The reference; ``state.swing_target`` is its landing point.
        """
        state = self.state
        phase = state.step_time / self.model.t_ssp
        off_x = step[0] + pivot_to_point[0]
        off_y = step[1] + pivot_to_point[1]
        c, s = frame.cos, frame.sin
        target = np.array([pivot[0] + c * off_x - s * off_y, pivot[1] + s * off_x + c * off_y])
        state.swing_target = target
        assert self._trajectory is not None  # start_swing() came first
        position, velocity = self._trajectory.evaluate(target, phase, self.model.t_ssp)
        if self._kick_step == state.step_count:
            # A probing poke: out through the box's near face and back onto the swing path,
            # which still lands where the stepping law says.
            bump, bump_rate = poke_profile(phase, *POKE_WINDOW)
            position[:2] += self._poke_reach * bump
            velocity[:2] += self._poke_reach * bump_rate / self.model.t_ssp
        return SwingReference(state.swing, position, velocity)
