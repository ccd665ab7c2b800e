"""Joint PD in MuJoCo's actuators: the 2 kHz discrete PD law without a Python round trip.

The controller's joint PD runs every simulation step on the motors' measured state,

    τ_k = clip(K_p (qᵈ + q̇ᵈ t_k − q_k) + K_d (q̇ᵈ − q̇_k) + τ_ff, ±τ_max),   t_k = k Δt,

with the targets (qᵈ, q̇ᵈ, τ_ff) of the last control tick and t_k the time since it. Written in
Python it cost a round trip per 0.5 ms step. Each motor here becomes a MuJoCo actuator that
evaluates the same law inside ``mj_step``, so the runner steps the physics a whole control
tick at a time. With a joint transmission of gear g the actuator length is g q and its velocity
g q̇, and its force (motor side, joint torque g × force) is

    force = act + b₁ (g q) + b₂ (g q̇),     b₁ = −K_p / g²,  b₂ = −K_d / g²,
    act_k = act_0 + k Δt · ctrl,            act_0 = (K_p qᵈ + K_d q̇ᵈ + τ_ff) / g,
                                            ctrl = K_p q̇ᵈ / g,

``act`` an integrator state that the tick sets and MuJoCo advances by explicit Euler (its
``act_dot = ctrl``), clamped to the motor's force range ±τ_max / g, which is the model's own
``ctrlrange`` moved to ``forcerange``: the same limit on the same motor torque. The
integrator is MuJoCo's Euler (the model's), which treats only joint damping implicitly: the
velocity term b₂ acts explicitly, as the discrete PD does, and adds no damping the real motors
would not have. ``tests/test_robots_servos.py`` checks the torques against the discrete law
step by step on a recorded walking trajectory.
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np

from safewalk.kernel_types import F1, F2


def make_pd_servos(spec: mujoco.MjSpec) -> None:
    """Turn every actuator of ``spec`` (the robot's motors) into a PD servo, in place.

    Gain 1 on an integrator state, affine bias (set each tick by `PdServos.command`), no
    control limit, and the control range moved to the force range (motor side).

    Raises:
        ValueError: An actuator has no control range or is not a plain motor.
    """
    for actuator in spec.actuators:
        low, high = actuator.ctrlrange
        if actuator.ctrllimited == mujoco.mjtLimited.mjLIMITED_FALSE or not low < high:
            raise ValueError(f"actuator '{actuator.name}' has no control range to move")
        if (actuator.dyntype != mujoco.mjtDyn.mjDYN_NONE
                or actuator.biastype != mujoco.mjtBias.mjBIAS_NONE):
            raise ValueError(f"actuator '{actuator.name}' is not a plain motor")
        actuator.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.gainprm = np.eye(1, len(actuator.gainprm)).ravel()
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        actuator.biasprm = np.zeros(len(actuator.biasprm))
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [low, high]


@numba.njit((F1, F1, F1, F1, F1, F1, F1, F1, F1, F2), cache=True)
def servo_command_nb(kp: np.ndarray, kd: np.ndarray, q_des: np.ndarray, qdot_des: np.ndarray,
                     tau_ff: np.ndarray, inv_gear: np.ndarray, act: np.ndarray,
                     ctrl: np.ndarray, bias_scale: np.ndarray, biasprm: np.ndarray) -> None:
    """act₀, its rate and the affine bias of each servo (module docstring), in place.

    Args:
        kp: Joint stiffness (nu,) [N·m/rad].
        kd: Joint damping (nu,) [N·m·s/rad].
        q_des: Position reference (nu,) [rad].
        qdot_des: Velocity reference (nu,) [rad/s].
        tau_ff: Feed-forward joint torque (nu,) [N·m].
        inv_gear: 1 / g (nu,).
        act: Receives act₀ (MjData.act).
        ctrl: Receives the rate of act (MjData.ctrl).
        bias_scale: 1 / g² (nu,).
        biasprm: The actuators' bias parameters (MjModel.actuator_biasprm), columns 1, 2 set.
    """
    for i in range(kp.shape[0]):
        act[i] = (kp[i] * q_des[i] + kd[i] * qdot_des[i] + tau_ff[i]) * inv_gear[i]
        ctrl[i] = kp[i] * qdot_des[i] * inv_gear[i]
        biasprm[i, 1] = -kp[i] * bias_scale[i]
        biasprm[i, 2] = -kd[i] * bias_scale[i]


@numba.njit((F1, F1, F1, F1), cache=True)
def servo_read_nb(force: np.ndarray, gear: np.ndarray, force_max: np.ndarray,
                  tau: np.ndarray) -> bool:
    """Joint torques g × force into ``tau``; whether a servo is at its force limit."""
    saturated = False
    for i in range(force.shape[0]):
        tau[i] = force[i] * gear[i]
        if abs(force[i]) >= force_max[i]:
            saturated = True
    return saturated


class PdServos:
    """Commands the PD servos of `make_pd_servos` and reads what they applied.

    Args:
        model: The compiled scene; its actuators are the robot's motors, made servos.
        gear: Gear ratio of each motor (nu,).
        force_max: Motor-side force limit of each motor (nu,) [N·m].

    Raises:
        ValueError: The actuators are not PD servos, or the integrator is not Euler.

    Attributes:
        tau: Joint torques of the last completed simulation step (nu,) [N·m], after `read`.
        saturated: Whether a motor was at its limit in that step, after `read`.
    """

    def __init__(self, model: mujoco.MjModel, gear: np.ndarray, force_max: np.ndarray) -> None:
        if model.nu != gear.shape[0] or np.any(model.actuator_dyntype
                                               != mujoco.mjtDyn.mjDYN_INTEGRATOR):
            raise ValueError("PdServos needs a model whose actuators are all PD servos")
        if model.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:
            # The implicit integrators treat the velocity term b₂ implicitly: damping that
            # the discrete 2 kHz PD of the real motors does not have.
            raise ValueError("PdServos needs MuJoCo's Euler integrator (explicit actuator "
                             "velocity terms)")
        self._biasprm = model.actuator_biasprm
        self._gear = np.ascontiguousarray(gear, dtype=float)
        self._inv_gear = 1.0 / self._gear
        self._inv_gear_sq = self._inv_gear * self._inv_gear
        self._force_max = np.ascontiguousarray(force_max, dtype=float)
        self.tau = np.zeros(model.nu)
        self.saturated = False

    def command(self, data: mujoco.MjData, kp: np.ndarray, kd: np.ndarray, q_des: np.ndarray,
                qdot_des: np.ndarray, tau_ff: np.ndarray) -> None:
        """Hold a control tick's targets until the next command (module docstring).

        Args:
            data: The simulation, between ``mj_step1`` and ``mj_step2`` of the tick's step.
            kp: Joint stiffness (nu,) [N·m/rad].
            kd: Joint damping (nu,) [N·m·s/rad].
            q_des: Position reference at the tick (nu,) [rad].
            qdot_des: Velocity reference (nu,) [rad/s]; the position reference moves at it.
            tau_ff: Feed-forward joint torque (nu,) [N·m].
        """
        servo_command_nb(kp, kd, q_des, qdot_des, tau_ff, self._inv_gear, data.act, data.ctrl,
                         self._inv_gear_sq, self._biasprm)

    def read(self, data: mujoco.MjData) -> None:
        """Sets ``tau`` and ``saturated`` from the last completed step's actuator forces."""
        self.saturated = servo_read_nb(data.actuator_force, self._gear, self._force_max,
                                       self.tau)
