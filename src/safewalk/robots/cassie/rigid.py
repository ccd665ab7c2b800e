"""Cassie's tarsus as a function of its knee with both leg springs at rest (the rigid leg).

With the shin and heel springs at rest the achilles loop makes the tarsus angle a function of
the knee alone. The controller computes the swing foot "as if the springs were at zero" with it,
which keeps the ~40 Hz spring ringing out of the swing-leg feedback (``docs/design.md`` §5.1).
The map is solved once by Gauss-Newton on the achilles connect constraint and tabulated.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safewalk.robots.cassie.index import CassieIndex

# Number of tabulated knee angles for the rigid (spring-free) tarsus map.
_TARSUS_TABLE_SIZE = 64
# Knee range of the table [rad]: walking stays well inside it; the loop has no solution near the
# knee's joint limits.
_KNEE_TABLE_RANGE = (-2.3, -0.7)


class RigidLegMap:
    """Tarsus angle as a function of knee angle with both springs at zero.

    Args:
        model: Compiled model holding Cassie.
        index: Its index maps.
    """

    def __init__(self, model: mujoco.MjModel, index: CassieIndex) -> None:
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, index.home_key)
        leg = index.legs[0]
        self.knee = np.linspace(*_KNEE_TABLE_RANGE, _TARSUS_TABLE_SIZE)
        self.tarsus = np.empty_like(self.knee)
        rod_joint = model.joint("left-achilles-rod")
        tarsus_dof = model.joint("left-tarsus").dofadr[0]
        free = np.r_[tarsus_dof, rod_joint.dofadr[0] + np.arange(3)]
        data.qpos[leg.spring_qpos] = 0.0
        home_qpos = data.qpos.copy()
        jac1, jac2 = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        # Sweep outward from the home knee angle, warm-starting each solve from its neighbour:
        # Gauss-Newton on the loop closure only converges from nearby configurations.
        home_knee = home_qpos[leg.knee_qpos]
        start = int(np.searchsorted(self.knee, home_knee))
        for order in (range(start, len(self.knee)), range(start - 1, -1, -1)):
            data.qpos[:] = home_qpos
            for i in order:
                data.qpos[leg.knee_qpos] = self.knee[i]
                for _ in range(30):
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_comPos(model, data)
                    residual, jac = _connect_residual(model, data, leg.achilles_eq, jac1, jac2)
                    if np.linalg.norm(residual) < 1e-10:
                        break
                    step = np.linalg.lstsq(jac[:, free], -residual, rcond=None)[0]
                    dq = np.zeros(model.nv)
                    dq[free] = step
                    mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
                else:
                    raise RuntimeError(f"rigid tarsus map did not converge at knee {self.knee[i]}")
                self.tarsus[i] = data.qpos[leg.tarsus_qpos]

    def __call__(self, knee: float | np.ndarray) -> float | np.ndarray:
        """Rigid tarsus angle(s) [rad] for knee angle(s) [rad] (linear interpolation)."""
        return np.interp(knee, self.knee, self.tarsus)


def _connect_residual(
    model: mujoco.MjModel, data: mujoco.MjData, eq: int, jac1: np.ndarray, jac2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position residual p1 - p2 of a connect equality and its Jacobian (3 x nv)."""
    b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
    p1 = data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 0:3]
    p2 = data.xpos[b2] + data.xmat[b2].reshape(3, 3) @ model.eq_data[eq, 3:6]
    mujoco.mj_jac(model, data, jac1, None, p1, b1)
    mujoco.mj_jac(model, data, jac2, None, p2, b2)
    return p1 - p2, jac1 - jac2
