"""Interaction force between the swing foot and a box, without a force sensor.

Pure math of the paper's section 3.1: the centroidal force estimate, its blend with the
impedance estimate (formed on the joint side by ``safewalk.estimation.online``), a contact
detector driven by the controller's own signals, and a recorder that collects the samples the
mass estimators need.

Sign convention for the whole module: every force returned is the force the robot exerts ON
THE BOX, in the world frame (``z`` up), the quantity :mod:`safewalk.estimation.mass` expects.
The force on the robot is its negative.
"""

from __future__ import annotations

import math
from collections.abc import Hashable

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from safewalk.estimation.samples import ContactWindow
from safewalk.geometry import GRAVITY

# One recorded sample: time [s], force on the box [N], box velocity and acceleration (xy).
_Row = tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]

__all__ = [
    "ContactDetector",
    "WindowRecorder",
    "blend",
    "centroidal_force_nb",
    "centroidal_interaction_force",
]


def _vector3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    # The method, not np.all: the function's dispatch costs more than the test here.
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return arr


@numba.njit(cache=True)
def centroidal_force_nb(total_mass: float, com_acc: NDArray[np.float64],
                        ground_force: NDArray[np.float64], g: float) -> NDArray[np.float64]:
    """The arithmetic of :func:`centroidal_interaction_force`, unchecked (for compiled callers).

    ``f_ground − M (a_com − g_vec)`` with ``g_vec = (0, 0, −g)``, component by component.

    Args:
        total_mass: Robot mass ``M`` [kg].
        com_acc: Centre-of-mass acceleration (3,) [m/s²].
        ground_force: Ground reaction force on the robot (3,) [N].
        g: Gravitational acceleration [m/s²].

    Returns:
        The force on the box (3,) [N].

    Raises:
        ValueError: An input is not of shape (3,).
    """
    if com_acc.shape[0] != 3 or ground_force.shape[0] != 3:
        raise ValueError("com_acc and ground_force must have shape (3,)")
    out = np.empty(3)
    out[0] = ground_force[0] - total_mass * com_acc[0]
    out[1] = ground_force[1] - total_mass * com_acc[1]
    out[2] = ground_force[2] - total_mass * (com_acc[2] + g)
    return out


def centroidal_interaction_force(
    total_mass: float, com_acc: ArrayLike, ground_force_nominal: ArrayLike, g: float = GRAVITY
) -> NDArray[np.float64]:
    """Force on the box from the robot's centroidal dynamics, ``f^cm`` of the paper.

    The robot's linear momentum balance is ``M a_com = f_ground + f_ext + M g_vec`` with
    ``g_vec = (0, 0, −g)``, so the environment's force on the robot is
    ``f_ext = M (a_com − g_vec) − f_ground`` (paper: ``f_int + f_ground = M (p̈ − g)``).
    This returns the reaction, the force ON THE BOX: ``−f_ext = f_ground − M (a_com − g_vec)``.
    With the whole-body controller's nominal ground force for ``f_ground`` any error in that
    nominal force passes one to one into the estimate.

    Args:
        total_mass: Robot mass ``M`` [kg], > 0.
        com_acc: Centre-of-mass acceleration ``a_com``, world frame [m/s²], shape (3,).
        ground_force_nominal: Ground reaction force on the robot, world frame [N], shape (3,).
        g: Gravitational acceleration [m/s²], > 0.

    Returns:
        The force on the box [N], shape (3,).

    Raises:
        ValueError: On NaN input, wrong shapes or a non-positive mass or ``g``.
    """
    if not (math.isfinite(total_mass) and total_mass > 0.0):
        raise ValueError(f"total_mass must be finite and > 0, got {total_mass!r}")
    if not (math.isfinite(g) and g > 0.0):
        raise ValueError(f"g must be finite and > 0, got {g!r}")
    acc = _vector3(com_acc, "com_acc")
    f_ground = _vector3(ground_force_nominal, "ground_force_nominal")
    return centroidal_force_nb(float(total_mass), acc, f_ground, float(g))


def blend(f_cm: ArrayLike, f_imp: ArrayLike, gamma: float) -> NDArray[np.float64]:
    """The paper's blended estimate ``f̂ = γ f_cm + (1 − γ) f_imp``.

    Args:
        f_cm: Centroidal estimate [N], any shape (e.g. (3,) or (N, 3)).
        f_imp: Impedance estimate [N], same shape as ``f_cm``.
        gamma: Weight ``γ`` of the centroidal estimate, in [0, 1].

    Returns:
        The blended force [N], same shape as the inputs.

    Raises:
        ValueError: On ``gamma`` outside [0, 1], NaN input or different shapes.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
    cm = np.asarray(f_cm, dtype=float)
    imp = np.asarray(f_imp, dtype=float)
    if cm.shape != imp.shape:
        raise ValueError(f"f_cm and f_imp must have the same shape, got {cm.shape}, {imp.shape}")
    for name, arr in (("f_cm", cm), ("f_imp", imp)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    return gamma * cm + (1.0 - gamma) * imp


class ContactDetector:
    """Foot-box contact from the controller's own signals, with hysteresis.

    Contact starts when the foot is near the box (``distance < d_near``) and either the swing
    foot's tracking error exceeds ``e_on`` or the box moves faster than ``v_on``. It ends
    when, for ``t_hold`` seconds without interruption, either the error is below ``e_off``
    and the box speed below ``v_off``, or the foot is farther than ``d_far`` from the box (a
    box still coasting after the foot left is not being pushed). The gaps between the on and
    off thresholds keep sensor noise from toggling the state.

    Args:
        e_on: Tracking-error norm that starts contact [m].
        e_off: Tracking-error norm below which contact may end [m], <= ``e_on``.
        v_on: Box speed that starts contact [m/s].
        v_off: Box speed below which contact may end [m/s], <= ``v_on``.
        d_near: Foot-box distance below which contact may start [m].
        d_far: Foot-box distance above which contact may end [m], >= ``d_near``.
        t_hold: Time the end condition must hold [s], >= 0.
    """

    def __init__(
        self,
        e_on: float = 0.03,
        e_off: float = 0.015,
        v_on: float = 0.02,
        v_off: float = 0.01,
        d_near: float = 0.05,
        d_far: float = 0.10,
        t_hold: float = 0.02,
    ) -> None:
        values = {
            "e_on": e_on,
            "e_off": e_off,
            "v_on": v_on,
            "v_off": v_off,
            "d_near": d_near,
            "d_far": d_far,
            "t_hold": t_hold,
        }
        for name, value in values.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if e_off > e_on or v_off > v_on:
            raise ValueError("off-thresholds must not exceed on-thresholds (e_off, v_off)")
        if d_far < d_near:
            raise ValueError("d_far must be >= d_near")
        self._e_on, self._e_off = float(e_on), float(e_off)
        self._v_on, self._v_off = float(v_on), float(v_off)
        self._d_near, self._d_far = float(d_near), float(d_far)
        self._t_hold = float(t_hold)
        self.reset()

    def reset(self) -> None:
        """Forget the state: no contact, no time seen."""
        self._active = False
        self._quiet_since: float | None = None
        self._t_last = -math.inf

    @property
    def active(self) -> bool:
        """Whether contact is on, as of the last :meth:`update`."""
        return self._active

    def update(
        self, t: float, tracking_error_m: float, box_speed_mps: float, foot_box_distance_m: float
    ) -> bool:
        """Advance the detector to time ``t``.

        Args:
            t: Time [s], non-decreasing over calls.
            tracking_error_m: Norm of the swing foot's tracking error [m].
            box_speed_mps: Box horizontal speed [m/s].
            foot_box_distance_m: Distance from the swing foot to the box surface [m].

        Returns:
            Whether contact is on after this sample.

        Raises:
            ValueError: On NaN input or time going backwards.
        """
        if not (math.isfinite(t) and math.isfinite(tracking_error_m)
                and math.isfinite(box_speed_mps) and math.isfinite(foot_box_distance_m)):
            args = {
                "t": t,
                "tracking_error_m": tracking_error_m,
                "box_speed_mps": box_speed_mps,
                "foot_box_distance_m": foot_box_distance_m,
            }
            name, value = next((k, v) for k, v in args.items() if not math.isfinite(v))
            raise ValueError(f"{name} must be finite, got {value!r}")
        if t < self._t_last:
            raise ValueError(f"t went backwards: {t} < {self._t_last}")
        self._t_last = t

        if not self._active:
            near = foot_box_distance_m < self._d_near
            if near and (tracking_error_m > self._e_on or box_speed_mps > self._v_on):
                self._active = True
                self._quiet_since = None
            return self._active

        settled = tracking_error_m < self._e_off and box_speed_mps < self._v_off
        if settled or foot_box_distance_m > self._d_far:
            if self._quiet_since is None:
                self._quiet_since = t
            # 1 ns of slack so that a hold of k ticks ends on the k-th tick despite rounding.
            if t - self._quiet_since >= self._t_hold - 1e-9:
                self._active = False
                self._quiet_since = None
        else:
            self._quiet_since = None
        return self._active


class WindowRecorder:
    """Collects (t, f̂, v, a) samples per obstacle while contact is on.

    Each uninterrupted stretch of contact with one obstacle is an episode; :meth:`windows`
    gives them separately and :meth:`window` concatenated (the estimators skip the time gaps
    between episodes where they integrate). Memory is bounded by ``max_samples`` per
    obstacle: later samples are dropped, as the estimate is built from the first ones (the
    paper's ``N_est``).

    Args:
        max_samples: Most samples kept per obstacle; ``None`` for no limit.
    """

    def __init__(self, max_samples: int | None = None) -> None:
        if max_samples is not None and max_samples < 1:
            raise ValueError(f"max_samples must be >= 1 or None, got {max_samples}")
        self._max = max_samples
        # Per obstacle: closed and open episodes, each a list of (t, f, v, a) rows.
        self._episodes: dict[Hashable, list[list[_Row]]] = {}
        self._open: set[Hashable] = set()
        self._has_acc: dict[Hashable, bool] = {}
        self._count: dict[Hashable, int] = {}

    def n_samples(self, obstacle_id: Hashable) -> int:
        """Samples recorded for ``obstacle_id`` (0 if none)."""
        return self._count.get(obstacle_id, 0)

    def close(self, obstacle_id: Hashable) -> None:
        """End the open contact episode with ``obstacle_id``, as a sample out of contact does."""
        self._open.discard(obstacle_id)

    def update(
        self,
        obstacle_id: Hashable,
        in_contact: bool,
        t: float,
        f: ArrayLike,
        v: ArrayLike,
        a: ArrayLike | None = None,
    ) -> None:
        """Record one sample if ``in_contact``; a sample out of contact closes the episode.

        Args:
            obstacle_id: Opaque id of the obstacle.
            in_contact: Contact state (e.g. from :class:`ContactDetector`).
            t: Time [s], increasing within an obstacle's samples.
            f: Estimated force on the box, world frame [N], shape (3,).
            v: Box velocity [m/s], shape (2,) or (3,) (x, y kept).
            a: Box acceleration [m/s²], shape (2,) or (3,), or ``None``; the choice must be
                the same for all samples of an obstacle.

        Raises:
            ValueError: On NaN or ill-shaped input, time not increasing, or mixing samples
                with and without acceleration for one obstacle.
        """
        if not in_contact:
            self.close(obstacle_id)
            return
        if self._max is not None and self.n_samples(obstacle_id) >= self._max:
            return
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        f_arr = _vector3(f, "f")
        v_arr = self._planar(v, "v")
        a_arr = None if a is None else self._planar(a, "a")
        has_acc = self._has_acc.setdefault(obstacle_id, a_arr is not None)
        if has_acc != (a_arr is not None):
            raise ValueError("a must be given for all samples of an obstacle or for none")
        episodes = self._episodes.setdefault(obstacle_id, [])
        if episodes and t <= episodes[-1][-1][0]:
            raise ValueError(f"t must increase per obstacle: {t} <= {episodes[-1][-1][0]}")
        if obstacle_id not in self._open:
            episodes.append([])
            self._open.add(obstacle_id)
        episodes[-1].append((float(t), f_arr, v_arr, a_arr))
        self._count[obstacle_id] = self.n_samples(obstacle_id) + 1

    @staticmethod
    def _planar(x: ArrayLike, name: str) -> NDArray[np.float64]:
        arr = np.asarray(x, dtype=float)
        if arr.shape not in ((2,), (3,)):
            raise ValueError(f"{name} must have shape (2,) or (3,), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN or inf")
        return arr[:2]

    def _to_window(self, obstacle_id: Hashable, rows: list[_Row]) -> ContactWindow:
        if not rows:
            return ContactWindow(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 2)))
        t = np.array([r[0] for r in rows])
        f = np.array([r[1] for r in rows])
        v = np.array([r[2] for r in rows])
        a = np.array([r[3] for r in rows]) if self._has_acc[obstacle_id] else None
        return ContactWindow(t, f, v, a)

    def windows(self, obstacle_id: Hashable) -> tuple[ContactWindow, ...]:
        """One window per contact episode with ``obstacle_id``, in time order."""
        episodes = self._episodes.get(obstacle_id, [])
        return tuple(self._to_window(obstacle_id, rows) for rows in episodes)

    def window(self, obstacle_id: Hashable) -> ContactWindow:
        """All samples of ``obstacle_id`` in one window (empty if none)."""
        rows = [r for ep in self._episodes.get(obstacle_id, []) for r in ep]
        return self._to_window(obstacle_id, rows)
