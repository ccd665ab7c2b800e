"""Numba kernels of the whole-body controller's linear algebra.

The same algebra in plain numpy (``tests/wbc_reference.py``, the reference the tests check
these kernels against) spends most of its 40–90 µs per call in Python and LAPACK-wrapper
overhead on matrices of at most 24×32. These kernels do the same math in compiled loops,
including the compact SVDs (a one-sided Jacobi SVD: LAPACK's ``gesdd`` through numba costs
~16 µs on a 12×10 matrix, mostly fixed overhead), and the fused :func:`wbc_solve_nb` does a
whole planner tick's algebra in one call (``docs/design.md`` §5.9; the Python glue of ~20 array
hand-overs per call was a third of the prototype's planner cost).

Conventions shared by every kernel:

* Inputs are float64 (``motor_dofs`` int64, ``passive_mask`` bool) and, for speed, C-contiguous;
  other dtypes or layouts still work but compile (and cache) one more specialisation each.
* Outputs are freshly allocated; no input is modified.
* Shapes are checked and a mismatch raises ``ValueError`` instead of reading out of bounds
  (numba does not bounds-check indexing).
* A truncated pseudo-inverse keeps the singular values σ_i > rcond·σ_max, exactly the rule of
  ``np.linalg.lstsq`` and of the reference's ``projected_ik``.
* A non-finite matrix reaching an SVD raises ``ValueError`` (the reference raises
  ``LinAlgError``) rather than silently truncating everything to rank 0; non-finite errors,
  velocities or bias forces propagate into the outputs as in the reference.

No kernel uses ``fastmath``: reassociation and FMA contraction let LLVM round differently
depending on what it inlined, so a kernel compiled in this process and the same kernel loaded
from the on-disk cache gave results a few ulps apart, and runs stopped being bit-identical
across processes (``tests/test_runner_determinism.py``). Plain IEEE arithmetic rounds the same
whatever the compilation context.

All kernels use ``cache=True``. The one the controller calls, :func:`wbc_solve_nb`, carries
its argument types (``safewalk.kernel_types``) and compiles at import (the first import in a
fresh environment takes seconds, see ``benchmarks/bench_kernels.py``; later ones load the
cache in a fraction of that), so no episode ever pays for compilation. The cache lives in
``__pycache__`` next to this file, or, for a read-only install, in numba's user cache directory
(``NUMBA_CACHE_DIR`` overrides it). The other kernels compile lazily for the types they get.
"""

from __future__ import annotations

import numba
import numpy as np

from safewalk.kernel_types import B1, BOOL, F1, F2, F8, I1, I8
from safewalk.wbc.linalg import (
    cholesky_solve,
    full_row_rank_solve,
    gram_cholesky,
    locked_nullspace_basis_nb,
    matmul,
    nullspace_reduce_nb,
    rank_at,
    svd_compact,
)


@numba.njit(cache=True)
def projected_ik_nb(
    task_jac: np.ndarray,
    basis: np.ndarray,
    scaled_error: np.ndarray,
    task_velocity: np.ndarray,
    rcond: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Projection IK Δq = Z (J_ξ Z)⁺ e, q̇ᵈ = Z (J_ξ Z)⁺ ξ̇ᵈ (compiled ``projected_ik``).

    When the (k, r) reduced Jacobian A = J_ξ Z provably has full row rank at the cut-off (every
    singular value kept), A⁺ = Aᵀ (A Aᵀ)⁻¹ is applied through a Cholesky factor of the k × k
    Gram matrix (:func:`full_row_rank_solve`, the usual case, a fraction of an SVD's cost).
    Otherwise A⁺ comes from a compact SVD U Σ Vᵀ truncated at σ_i > rcond·σ_max, applied as
    Z V Σ⁻¹ (Uᵀ [e, ξ̇ᵈ]) without forming the pseudo-inverse. The result does not depend on
    which orthonormal basis Z of the null space is passed.

    Args:
        task_jac: J_ξ, shape (k, n).
        basis: Z, orthonormal null-space basis of the constraints, shape (n, r).
        scaled_error: e = k ΔT (ξᵈ − ξ), shape (k,) [task units].
        task_velocity: ξ̇ᵈ, shape (k,) [task units/s].
        rcond: Relative singular-value cut-off (the reference's default is 1e-4).

    Returns:
        (dq (n,) [rad or m], qdot (n,) [rad/s or m/s], rank): rank is the number of singular
        values kept. Where the reference raises on an all-zero J_ξ Z, this returns rank 0 and
        zero motion.

    Raises:
        ValueError: If the shapes disagree.
    """
    k, n = task_jac.shape
    if basis.shape[0] != n or scaled_error.shape[0] != k or task_velocity.shape[0] != k:
        raise ValueError("projected_ik_nb: shapes of J_xi, Z, error and velocity disagree")
    reduced = matmul(task_jac, basis)
    fast = full_row_rank_solve(reduced, scaled_error, task_velocity, rcond)
    if fast is not None:
        both = matmul(basis, fast)
        return both[:, 0].copy(), both[:, 1].copy(), k
    u, s, vt = svd_compact(reduced)
    rank = rank_at(s, rcond)
    r = basis.shape[1]
    # y = V_rank Σ⁻¹ U_rankᵀ [e, ξ̇ᵈ], one (r, 2) pass for both right-hand sides.
    y = np.zeros((r, 2))
    for t in range(rank):
        c_err = 0.0
        c_vel = 0.0
        for i in range(k):
            c_err += u[i, t] * scaled_error[i]
            c_vel += u[i, t] * task_velocity[i]
        c_err /= s[t]
        c_vel /= s[t]
        for j in range(r):
            y[j, 0] += vt[t, j] * c_err
            y[j, 1] += vt[t, j] * c_vel
    both = matmul(basis, y)
    return both[:, 0].copy(), both[:, 1].copy(), rank


@numba.njit(cache=True)
def gravity_feedforward_nb(
    basis: np.ndarray,
    motor_dofs: np.ndarray,
    bias: np.ndarray,
    passive_mask: np.ndarray,
    rcond: float,
) -> np.ndarray:
    """Motor torques τ solving Z[motor_dofs]ᵀ τ = Zᵀ c in the least-squares sense.

    Static balance S τ + J_hᵀ λ = c projected onto null(J_h) drops the constraint forces λ.
    When the (r, nu) system provably has full column rank at the cut-off, the normal equations
    by Cholesky give the same answer (``linalg.gram_cholesky``); otherwise the truncated SVD.
    The (r, nu) system is solved in the least-squares, minimum-norm sense with singular values
    σ_i ≤ rcond·σ_max discarded, as ``np.linalg.lstsq(lhs, rhs, rcond)`` does (``docs/design.md``
    §5.10: no regularised normal equations). Passive motors are zeroed after the solve.

    Args:
        basis: Z for the feed-forward constraint set, shape (n, r).
        motor_dofs: Dof index of each motor, int64, shape (nu,).
        bias: c = MuJoCo's ``qfrc_bias``, shape (n,) [N or N·m].
        passive_mask: True for motors that must carry no torque, bool, shape (nu,).
        rcond: Relative singular-value cut-off.

    Returns:
        Joint-side motor torques τ, shape (nu,) [N·m].

    Raises:
        ValueError: If the shapes disagree or a motor dof is out of range.
    """
    n, r = basis.shape
    nu = motor_dofs.shape[0]
    if bias.shape[0] != n or passive_mask.shape[0] != nu:
        raise ValueError("gravity_feedforward_nb: shapes of Z, bias and passive_mask disagree")
    lhs = np.empty((r, nu))
    for j in range(nu):
        dof = motor_dofs[j]
        if dof < 0 or dof >= n:
            raise ValueError("gravity_feedforward_nb: motor dof out of range")
        for i in range(r):
            lhs[i, j] = basis[dof, i]
    rhs = np.zeros(r)
    for ell in range(n):
        c_ell = bias[ell]
        for i in range(r):
            rhs[i] += basis[ell, i] * c_ell
    # Full column rank proven (every singular value kept): the normal equations, lhsᵀ lhs τ =
    # lhsᵀ rhs, by Cholesky; else the truncated SVD.
    factor = gram_cholesky(lhs.T, rcond)
    if factor is not None:
        projected = np.zeros(nu)
        for j in range(nu):
            for i in range(r):
                projected[j] += lhs[i, j] * rhs[i]
        tau = cholesky_solve(factor, projected)
        for j in range(nu):
            if passive_mask[j]:
                tau[j] = 0.0
        return tau
    u, s, vt = svd_compact(lhs)
    rank = rank_at(s, rcond)
    tau = np.zeros(nu)
    for t in range(rank):
        coef = 0.0
        for i in range(r):
            coef += u[i, t] * rhs[i]
        coef /= s[t]
        for j in range(nu):
            tau[j] += vt[t, j] * coef
    for j in range(nu):
        if passive_mask[j]:
            tau[j] = 0.0
    return tau


@numba.njit((F2, I8, F2, F1, F1, F8, F2, BOOL, I1, F1, B1,
             F8, I8), cache=True)
def wbc_solve_nb(
    ik_constraints: np.ndarray,
    n_closure: int,
    task_jac: np.ndarray,
    scaled_error: np.ndarray,
    task_velocity: np.ndarray,
    ik_rcond: float,
    ff_rows: np.ndarray,
    ff_extends_ik: bool,
    motor_dofs: np.ndarray,
    bias: np.ndarray,
    passive_mask: np.ndarray,
    ff_rcond: float,
    n_dofs: int,
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """One control tick's algebra in one call: IK basis, projected IK, feed-forward basis and τ.

    The first ``n_closure`` constraint rows are the robot's closure (loops, locked joints):
    their basis is factorised with the locked joints taken out
    (:func:`locked_nullspace_basis_nb`) and the contact rows that follow are added to it
    (:func:`nullspace_reduce_nb`). Single support: the feed-forward set is the IK set plus
    ``ff_rows`` (``ff_extends_ik=True``), a reduction of the IK basis. Double support: it is the
    closure plus ``ff_rows`` (the feet's force rows, not their moments; ``ff_extends_ik=False``),
    a reduction of the closure basis. Only the first ``n_dofs`` columns (the robot's dofs) take
    part: the scene's other dofs (the boxes) have no rows and no motion.

    Args:
        ik_constraints: IK constraint rows J_h, closure first then contact, shape (m, ≥ n_dofs),
            full row rank.
        n_closure: Number of closure rows at the top of ``ik_constraints``.
        task_jac: J_ξ, shape (k, ≥ n_dofs).
        scaled_error: k ΔT (ξᵈ − ξ), shape (k,).
        task_velocity: ξ̇ᵈ, shape (k,).
        ik_rcond: Relative singular-value cut-off of the IK.
        ff_rows: Feed-forward rows added to the IK set or to the closure, shape (p, ≥ n_dofs).
        ff_extends_ik: Whether ``ff_rows`` extend the IK set (else the closure).
        motor_dofs: Dof index of each motor, int64, shape (nu,), each < n_dofs.
        bias: ``qfrc_bias``, shape (≥ n_dofs,).
        passive_mask: Motors forced to zero torque, bool, shape (nu,).
        ff_rcond: Relative singular-value cut-off of the feed-forward least squares.
        n_dofs: The robot's dofs, the leading columns.

    Returns:
        (dq, qdot, rank, tau): the :func:`projected_ik_nb` outputs over the robot's dofs, shape
        (n_dofs,), followed by the :func:`gravity_feedforward_nb` torques.

    Raises:
        ValueError: If the shapes disagree.
    """
    closure_basis = locked_nullspace_basis_nb(ik_constraints[:n_closure], n_dofs)
    if ik_constraints.shape[0] > n_closure:
        ik_basis = nullspace_reduce_nb(closure_basis, ik_constraints[n_closure:])
    else:
        ik_basis = closure_basis
    dq, qdot, rank = projected_ik_nb(
        task_jac[:, :n_dofs], ik_basis, scaled_error, task_velocity, ik_rcond
    )
    if ff_extends_ik:
        ff_basis = nullspace_reduce_nb(ik_basis, ff_rows)
    else:
        ff_basis = nullspace_reduce_nb(closure_basis, ff_rows)
    tau = gravity_feedforward_nb(ff_basis, motor_dofs, bias[:n_dofs], passive_mask, ff_rcond)
    return dq, qdot, rank, tau
