"""Test oracle: projection-based inverse kinematics and gravity feed-forward in plain numpy.

The controller runs the numba kernels of ``safewalk.wbc.kernels``; this is the same algebra
written with numpy's QR, SVD and least squares, which ``test_kernels.py`` checks the kernels
against and ``benchmarks/bench_kernels.py`` times them against.

The whole-body controller works in the null space of the holonomic constraints h(q) = 0 that
the controller treats as rigid: the four loop-closure connects, the frozen springs and the
stance-foot contact. With J_h their Jacobian (rows x nv) and Z an orthonormal basis of
null(J_h), the projector is N = Z Zᵀ and the projected task Jacobian is J = J_ξ N, whose
pseudo-inverse is Z (J_ξ Z)⁺ — so only a small (tasks x null-dim) matrix is ever decomposed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def nullspace_basis(constraint_jacobian: np.ndarray) -> np.ndarray:
    """Orthonormal basis Z of null(J_h) from a complete QR factorisation of J_hᵀ.

    J_hᵀ = Q R with Q square orthogonal; the columns of Q past the rank span null(J_h). A
    complete QR gives an exactly idempotent projector N = Z Zᵀ, unlike a damped
    I − J_hᵀ(J_h J_hᵀ + εI)⁻¹J_h (``docs/design.md`` §5.3).

    Args:
        constraint_jacobian: J_h, shape (m, n), assumed full row rank m < n (redundant rows
            removed by the caller).

    Returns:
        Z, shape (n, n - m), with J_h Z = 0 and Zᵀ Z = I.
    """
    m = constraint_jacobian.shape[0]
    q, _ = np.linalg.qr(constraint_jacobian.T, mode="complete")
    return q[:, m:]


class IkSolution(NamedTuple):
    """One projected-IK step.

    Attributes:
        dq: Position correction Δq = Z (J_ξ Z)⁺ e (nv,), e the task error scaled by k ΔT.
        qdot: Desired velocity q̇ᵈ = Z (J_ξ Z)⁺ ξ̇ᵈ (nv,).
        rank: Numerical rank of J_ξ Z used by the compact SVD.
        sigma_min: Smallest singular value kept [task units per rad].
    """

    dq: np.ndarray
    qdot: np.ndarray
    rank: int
    sigma_min: float


def projected_ik(
    task_jacobian: np.ndarray,
    basis: np.ndarray,
    scaled_error: np.ndarray,
    task_velocity: np.ndarray,
    rcond: float = 1e-4,
) -> IkSolution:
    """Projection IK q^d = q + ΔT J⁺ k(ξ^d − ξ), q̇^d = J⁺ ξ̇^d with J = J_ξ N.

    The pseudo-inverse comes from a compact SVD of J_ξ Z truncated at ``rcond`` times the
    largest singular value, which is the rank check near singularity: directions in which the
    outputs conflict or the leg is stretched get no motion instead of a huge one.

    Args:
        task_jacobian: J_ξ, shape (k, n).
        basis: Z, null-space basis of the constraints, shape (n, r).
        scaled_error: k ΔT (ξ^d − ξ), shape (k,).
        task_velocity: ξ̇^d, shape (k,).
        rcond: Relative singular-value cut-off.

    Returns:
        The IK step.
    """
    reduced = task_jacobian @ basis
    u, s, vt = np.linalg.svd(reduced, full_matrices=False)
    keep = s > rcond * s[0]
    inv = (vt[keep].T / s[keep]) @ u[:, keep].T  # (J_ξ Z)⁺, shape (r, k)
    both = inv @ np.column_stack((scaled_error, task_velocity))
    full = basis @ both
    return IkSolution(full[:, 0], full[:, 1], int(keep.sum()), float(s[keep][-1]))


def gravity_feedforward(
    basis: np.ndarray,
    motor_dofs: np.ndarray,
    bias_force: np.ndarray,
    passive_motors: np.ndarray | None = None,
    rcond: float = 1e-6,
) -> np.ndarray:
    """Motor torques that balance the bias forces with constraint forces doing the rest.

    Static balance M q̈ = 0 reads S τ + J_hᵀ λ = c(q, q̇) (c = MuJoCo's ``qfrc_bias``: gravity
    and Coriolis). Projecting onto null(J_h) removes the unknown constraint forces λ:
    Zᵀ S τ = Zᵀ c, i.e. Z[motor_dofs]ᵀ τ = Zᵀ c. It is solved by truncated-SVD least squares
    (regularised normal equations are not used: they shift the hip torques on the near-singular
    internal mode, ``docs/design.md`` §5.10).

    Args:
        basis: Z for the feed-forward constraint set (n, r).
        motor_dofs: Dof index of each motor (nu,).
        bias_force: c = ``qfrc_bias`` (n,).
        passive_motors: Boolean mask (nu,) of motors that must carry no torque (a passive
            stance ankle): their share of the solution is set to zero after the solve, the
            ground moment then carries it (``docs/design.md`` §5.4).
        rcond: Relative singular-value cut-off of the least-squares solve.

    Returns:
        Joint-side motor torques τ (nu,) [N·m].
    """
    lhs = basis[motor_dofs].T  # (r, nu)
    rhs = basis.T @ bias_force
    tau = np.linalg.lstsq(lhs, rhs, rcond=rcond)[0]
    if passive_motors is not None:
        tau[passive_motors] = 0.0
    return tau
