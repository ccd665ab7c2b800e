"""The two-legged robot as the gait, whole-body and estimation layers see it (no MuJoCo).

`Biped` is the contract between a robot (``safewalk.robots``, MuJoCo side) and the layers that
control it: a `Biped` implementation is the only reader of the robot's simulated state, and
everything a layer needs of the robot is one of its members. A second robot is a second
implementation; no layer changes (``docs/robots.md``).

Conventions: world frame, z up; legs are indexed ``LEFT = 0``, ``RIGHT = 1``; Jacobians are
taken with respect to the whole scene's generalised velocities (width ``nv``), the robot's own
``robot_nv`` dofs coming first; motor arrays are in actuator order, the motors of each leg
contiguous (`Biped.leg_motors`). Arrays returned by members are views refreshed by
`Biped.update` in place: copy what must outlive the next update.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LEFT, RIGHT = 0, 1
"""Leg indices."""


class Biped(Protocol):
    """A biped with point-like or line feet, driven by joint torques.

    Model facts (constant):

    Attributes:
        name: The robot's registry name.
        mass: Total mass [kg].
        nv: Generalised velocities of the scene (Jacobian width).
        robot_nv: The robot's own dofs, indices ``0 .. robot_nv − 1``.
        nu: Motors.
        motor_qpos: qpos address of each motor's joint (nu,).
        motor_dofs: dof address of each motor's joint (nu,).
        gear: Gear ratio of each motor, joint torque = gear × command (nu,).
        ctrl_max: Motor command limit, motor side (nu,) [N·m].
        foot_radius: Height of the tracked foot point above the floor when the foot rests
            on it [m]; also the foot's half width.
        foot_half_length: Half length of the foot's sole from its tracked point, toe to heel
            [m].
        foot_home_quat: Orientation of each foot in the home pose, robot facing +x (2, 4).
        pivot_to_point: Horizontal offset from the H-LIP pivot to the tracked swing point of a
            foot at home, robot facing +x, per leg (2, 2) [m].

    State, refreshed by `update` (world frame):

    Attributes:
        time: Simulation time of the state [s].
        qvel: Generalised velocities of the scene (nv,).
        bias: Bias forces c(q, q̇) (Coriolis, centrifugal, gravity) (nv,).
        motor_q: Motor joint positions (nu,) [rad].
        pelvis_xy: Pelvis position x, y [m].
        pelvis_quat: Pelvis orientation (4,).
        com: Centre of mass (3,) [m].
        com_jac: COM Jacobian (3, nv).
        com_velocity: COM velocity com_jac q̇ (3,) [m/s].
        pelvis_jac_pos: Pelvis origin Jacobian (3, nv).
        pelvis_jac_rot: Pelvis angular Jacobian (3, nv).
        pivot: H-LIP pivot of each leg, the point the stance ground force passes through
            (2, 3) [m].
        swing_point: Tracked point of each foot, as the swing controller sees it (2, 3) [m].
        swing_quat: Orientation of each foot, as the swing controller sees it (2, 4).
        foot_jac_pos: Jacobian of each foot's tracked point (2, 3, nv).
        foot_jac_rot: Angular Jacobian of each foot (2, 3, nv).
        foot_line: Horizontal unit direction of each foot (2, 3).
        holonomic_rows: Rows of the robot's internal holonomic constraints (closed kinematic
            loops), whose forces are unknown (m_h, nv).
        frozen_rows: Rows of the joints the controller treats as rigid (springs) (m_f, nv).
    """

    name: str
    mass: float
    nv: int
    robot_nv: int
    nu: int
    motor_qpos: IntArray
    motor_dofs: IntArray
    gear: FloatArray
    ctrl_max: FloatArray
    foot_radius: float
    foot_half_length: float
    foot_home_quat: FloatArray
    pivot_to_point: FloatArray

    time: float
    qvel: FloatArray
    bias: FloatArray
    motor_q: FloatArray
    pelvis_xy: FloatArray
    pelvis_quat: FloatArray
    com: FloatArray
    com_jac: FloatArray
    com_velocity: FloatArray
    pelvis_jac_pos: FloatArray
    pelvis_jac_rot: FloatArray
    pivot: FloatArray
    swing_point: FloatArray
    swing_quat: FloatArray
    foot_jac_pos: FloatArray
    foot_jac_rot: FloatArray
    foot_line: FloatArray
    holonomic_rows: FloatArray
    frozen_rows: FloatArray

    def update(self, data: Any) -> None:
        """Refresh every state array from the simulation state ``data`` (an ``MjData``)."""

    def touching(self, leg: int) -> bool:
        """Whether the foot's touch sensor reports floor contact."""

    def leg_motors(self, leg: int) -> slice:
        """Indices of one leg's motors in the motor arrays."""

    def contact_rows(self, leg: int, *, full: bool = False,
                     out: FloatArray | None = None) -> FloatArray:
        """Rows a stance foot's contact holds fixed.

        Args:
            leg: The stance leg.
            full: All six rows of the foot's pose (the feed-forward's rows), instead of the
                rows the contact holds in the IK (a line foot leaves its roll free).
            out: An array to fill.

        Returns:
            The rows, (k, nv): ``out``, or an array the caller must not keep or write (it may
            be a buffer the next ``update`` refills).
        """

    def feedforward_extra_rows(self, leg: int) -> FloatArray:
        """Rows the single-support feed-forward holds beyond the IK contact rows (p, nv).

        Not to be kept or written: it may be a buffer the next ``update`` refills.
        """

    def foot_orientation_rows(self, leg: int) -> FloatArray:
        """Axes (k, 3) of a swing foot's orientation task (a line foot's roll is left free).

        Not to be kept or written: it may be a buffer the next ``update`` refills.
        """

    def passive_motors(self, stance: int | None) -> NDArray[np.bool_]:
        """Motors that take no feed-forward torque with ``stance`` on the floor (None: both)."""

    def foot_front(self, leg: int) -> FloatArray:
        """Horizontal position of the foot's front end, world x, y (2,) [m]."""

    def swing_motor_jacobian(self, leg: int) -> FloatArray:
        """Jacobian of the foot point w.r.t. the leg's motors (3, n_leg_motors).

        Passive joints the motors drive (through closed loops) are included.
        """

    def mass_matrix(self) -> FloatArray:
        """Joint-space inertia of the robot's own dofs (robot_nv, robot_nv), last update's."""

    def applied_forces(self) -> FloatArray:
        """Known generalised forces on the robot's dofs (robot_nv,): motors, passive elements."""
