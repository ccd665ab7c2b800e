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

All kernels use ``cache=True``: the first call in a fresh environment compiles (seconds, see
``benchmarks/bench_kernels.py``) and writes the machine code to ``__pycache__`` next to this
file; later processes load it in a fraction of that.
"""

from __future__ import annotations

import numba
import numpy as np

# Let LLVM reassociate and fuse the dot-product and update loops so they vectorise. Results
# move by a few ulps, far inside the 1e-12 tests; "nnan"/"ninf" stay off so NaNs propagate.
_FASTMATH = {"reassoc", "contract", "nsz"}
# Hard cap on Jacobi sweeps; the controller's matrices converge in 5–8.
_MAX_SWEEPS = 30
# Smallest proven λ_min/λ_max of a Gram matrix that the Cholesky path of the IK accepts: its
# solution's relative error grows like cond(G)·ε, so above cond 1e7 (σ ratio ≈ 3e3) it would
# leave the 1e-9 agreement with the SVD path; such a Jacobian takes the SVD path.
_CHOLESKY_MIN_RATIO = 1e-7


@numba.njit(cache=True, fastmath=_FASTMATH)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dense product a b for small matrices, (p, q) @ (q, s) -> (p, s).

    Plain loops in i-l-j order (the inner loop runs along rows of b and of the result): no BLAS
    call overhead at these sizes, and any memory layout is accepted.
    """
    p, q = a.shape
    s = b.shape[1]
    out = np.zeros((p, s))
    for i in range(p):
        for ell in range(q):
            a_il = a[i, ell]
            if a_il != 0.0:  # Jacobians are sparse: skip the whole row update
                for j in range(s):
                    out[i, j] += a_il * b[ell, j]
    return out


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rank(s: np.ndarray, rcond: float) -> int:
    """Number of singular values kept, #{σ_i > rcond·σ_0} for σ sorted in descending order."""
    if s.size == 0:
        return 0
    cutoff = rcond * s[0]
    rank = 0
    while rank < s.size and s[rank] > cutoff:
        rank += 1
    return rank


@numba.njit(cache=True, fastmath=_FASTMATH)
def _orthogonalise_rows(w: np.ndarray) -> np.ndarray:
    """One-sided (Hestenes) Jacobi: rotate the rows of w in place until they are orthogonal.

    Each plane rotation of rows i, j zeroes their inner product γ = w_i·w_j: with α = ‖w_i‖²,
    β = ‖w_j‖², ζ = (β − α)/(2γ), t = sign(ζ)/(|ζ| + √(1 + ζ²)), c = 1/√(1 + t²), s = c t,
    (w_i, w_j) ← (c w_i − s w_j, s w_i + c w_j), and then α ← α − tγ, β ← β + tγ. Pairs are
    visited in round-robin (tournament) order, so consecutive rotations touch disjoint rows
    and the CPU overlaps their square roots and divisions (≈ 1.5× faster than row-cyclic).
    A sweep without a rotation (all |γ| ≤ b·ε·√(αβ)) ends the iteration.

    Args:
        w: Matrix (a, b), a ≤ b; overwritten by W = Q w with mutually orthogonal rows.

    Returns:
        Q, shape (a, a), orthogonal, so that the input equals Qᵀ W.
    """
    a, b = w.shape
    rot = np.eye(a)
    norm_sq = np.empty(a)
    tol = b * np.finfo(np.float64).eps
    players = a + a % 2  # an odd count gets a dummy row a ("bye")
    order = np.arange(players)
    for _ in range(_MAX_SWEEPS):
        # Fresh norms each sweep: the α/β updates drift by rounding within one.
        for i in range(a):
            acc = 0.0
            for c in range(b):
                acc += w[i, c] * w[i, c]
            norm_sq[i] = acc
        rotated = False
        for _round in range(players - 1):
            for slot in range(players // 2):
                i = order[slot]
                j = order[players - 1 - slot]
                if i >= a or j >= a:
                    continue
                gamma = 0.0
                for c in range(b):
                    gamma += w[i, c] * w[j, c]
                alpha = norm_sq[i]
                beta = norm_sq[j]
                if abs(gamma) <= tol * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = 1.0 / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                if zeta < 0.0:
                    t = -t
                cos = 1.0 / np.sqrt(1.0 + t * t)
                sin = cos * t
                for c in range(b):
                    w_i = w[i, c]
                    w_j = w[j, c]
                    w[i, c] = cos * w_i - sin * w_j
                    w[j, c] = sin * w_i + cos * w_j
                for c in range(a):
                    r_i = rot[i, c]
                    r_j = rot[j, c]
                    rot[i, c] = cos * r_i - sin * r_j
                    rot[j, c] = sin * r_i + cos * r_j
                norm_sq[i] = alpha - t * gamma
                norm_sq[j] = beta + t * gamma
            # Next round of the tournament: slot 0 stays, the others rotate by one.
            last = order[players - 1]
            for slot in range(players - 1, 1, -1):
                order[slot] = order[slot - 1]
            order[1] = last
        if not rotated:
            break
    return rot


@numba.njit(cache=True, fastmath=_FASTMATH)
def _svd_compact(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compact SVD x = U diag(σ) Vᵀ by one-sided Jacobi, the layout of ``np.linalg.svd``.

    The rows of the wide orientation (x if p ≤ q, else xᵀ) are orthogonalised: x_w = Qᵀ W,
    σ_t = ‖W_t‖, and the normalised rows W_t/σ_t are the right (wide) or left (tall) singular
    vectors. One-sided Jacobi computes small singular values to high relative accuracy, which
    the truncation at rcond·σ_max relies on.

    Args:
        x: Matrix (p, q).

    Returns:
        (u (p, s), sigma (s,), vt (s, q)) with s = min(p, q) and σ in descending order.
        Singular vectors of σ = 0 are returned as zero vectors: callers only use those of
        kept (positive) singular values.

    Raises:
        ValueError: If x has a NaN or infinite entry (NaN would compare false against the
            cut-off and pass for an all-truncated, zero-motion answer).
    """
    if not np.all(np.isfinite(x)):
        raise ValueError("svd: matrix has non-finite entries")
    p, q = x.shape
    wide = p <= q
    w = x.copy() if wide else np.ascontiguousarray(x.T)  # rows contiguous either way
    rot = _orthogonalise_rows(w)
    size, length = w.shape
    norms = np.empty(size)
    for t in range(size):
        acc = 0.0
        for c in range(length):
            acc += w[t, c] * w[t, c]
        norms[t] = np.sqrt(acc)
    order = np.argsort(-norms)
    sigma = norms[order]
    # x_w = Qᵀ Σ N with N the normalised rows: left factor Qᵀ, right factor N (sorted).
    left = np.empty((size, size))
    right = np.zeros((size, length))
    for t in range(size):
        src = order[t]
        for c in range(size):
            left[c, t] = rot[src, c]
        if sigma[t] > 0.0:
            inv = 1.0 / sigma[t]
            for c in range(length):
                right[t, c] = w[src, c] * inv
    if wide:
        return left, sigma, right
    return np.ascontiguousarray(right.T), sigma, np.ascontiguousarray(left.T)


@numba.njit(cache=True, fastmath=_FASTMATH)
def nullspace_basis_nb(jh: np.ndarray) -> np.ndarray:
    """Orthonormal basis Z of null(J_h): trailing columns of a complete Householder QR of J_hᵀ.

    J_hᵀ = H_0 H_1 ⋯ H_{m−1} R with reflectors H_k = I − τ_k v_k v_kᵀ, v_k zero above entry k
    and 1 at it. Q = H_0 ⋯ H_{m−1} is square orthogonal and its columns m … n−1 span
    null(J_h), so Z = H_0 ⋯ H_{m−1} [0; I_{n−m}] is built by applying the reflectors to the
    trailing identity columns in reverse order, never forming Q. The reflector sign follows
    LAPACK's ``dlarfg`` (β = −sign(α)‖x‖), so Z equals ``np.linalg.qr(jh.T, "complete")[0][:, m:]``
    up to rounding, not just up to a rotation.

    Args:
        jh: Constraint Jacobian J_h, shape (m, n), full row rank m < n (redundant rows removed
            by the caller; with dependent rows J_h Z = 0 still holds but Z misses the extra
            null directions).

    Returns:
        Z, shape (n, n − m), C-contiguous, with J_h Z = 0 and Zᵀ Z = I to rounding.

    Raises:
        ValueError: If m ≥ n.
    """
    m, n = jh.shape
    if m >= n:
        raise ValueError("nullspace_basis_nb: J_h needs fewer rows than columns")
    # Row k of `work` is column k of A = J_hᵀ, so every column operation of the QR runs along
    # contiguous memory. Column k is overwritten by R's diagonal and the reflector tail v_k.
    work = jh.copy()
    tau = np.zeros(m)
    for k in range(m):
        alpha = work[k, k]
        tail_sq = 0.0
        for i in range(k + 1, n):
            tail_sq += work[k, i] * work[k, i]
        if tail_sq == 0.0:
            continue  # already upper triangular in this column: H_k = I (τ_k = 0)
        beta = -np.copysign(np.sqrt(alpha * alpha + tail_sq), alpha)
        tau[k] = (beta - alpha) / beta
        scale = 1.0 / (alpha - beta)
        for i in range(k + 1, n):
            work[k, i] *= scale
        work[k, k] = beta
        # Apply H_k to the remaining columns j > k: a_j −= τ v (vᵀ a_j).
        for j in range(k + 1, m):
            dot = work[j, k]
            for i in range(k + 1, n):
                dot += work[k, i] * work[j, i]
            dot *= tau[k]
            work[j, k] -= dot
            for i in range(k + 1, n):
                work[j, i] -= dot * work[k, i]
    r = n - m
    basis = np.zeros((n, r))
    for c in range(r):
        basis[m + c, c] = 1.0
    proj = np.empty(r)
    for k in range(m - 1, -1, -1):
        if tau[k] == 0.0:
            continue
        # E −= τ v (vᵀ E) over rows k … n−1 (v_k = 1 implicit); row-wise for contiguity.
        for c in range(r):
            proj[c] = basis[k, c]
        for i in range(k + 1, n):
            v_i = work[k, i]
            for c in range(r):
                proj[c] += v_i * basis[i, c]
        for c in range(r):
            proj[c] *= tau[k]
            basis[k, c] -= proj[c]
        for i in range(k + 1, n):
            v_i = work[k, i]
            for c in range(r):
                basis[i, c] -= v_i * proj[c]
    return basis


@numba.njit(cache=True, fastmath=_FASTMATH)
def nullspace_reduce_nb(basis: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Restrict a null-space basis by extra constraint rows: Z' = Z W, W a basis of null(A Z).

    Every vector of null([J_h; A]) is Z y with A Z y = 0, so Z' = Z W with W an orthonormal
    basis of null(A Z) (Householder, as :func:`nullspace_basis_nb`) spans it, and
    Z'ᵀ Z' = Wᵀ Zᵀ Z W = I. This adds the stance-foot contact rows to the closure basis, and
    the roll row to the IK basis for the single-support feed-forward, without a QR of the
    whole stack.

    Args:
        basis: Z, orthonormal basis of null(J_h), shape (n, r).
        rows: Extra constraint rows A, shape (p, ≥ n): only the first n columns are read (the
            rest belong to dofs outside the basis, e.g. the boxes' free joints), with A Z of
            full row rank p < r.

    Returns:
        Z', shape (n, r − p), C-contiguous, orthonormal, spanning null([J_h; A]).

    Raises:
        ValueError: If rows has fewer than n columns or p ≥ r.
    """
    n = basis.shape[0]
    if rows.shape[1] < n:
        raise ValueError("nullspace_reduce_nb: rows have fewer columns than the basis has rows")
    return _matmul(basis, nullspace_basis_nb(_matmul(rows[:, :n], basis)))


@numba.njit(cache=True, fastmath=_FASTMATH)
def locked_nullspace_basis_nb(jh: np.ndarray, n: int) -> np.ndarray:
    """Orthonormal basis Z of null(J_h[:, :n]), locked joints taken out before the QR.

    A row with a single nonzero entry locks its dof (a joint the controller holds rigid, e.g.
    a spring): every null vector has a zero there. Such rows and their columns are removed, the
    other rows are factorised over the other columns (:func:`nullspace_basis_nb`), and the basis
    is put back with zeros at the locked dofs: a QR of (m − l) × (n − l) instead of m × n. Z
    spans the same space as the QR of the whole matrix; only the basis differs (the IK and the
    feed-forward do not depend on it).

    Args:
        jh: Constraint rows J_h, shape (m, ≥ n), full row rank; only the first n columns are
            read.
        n: Number of leading columns (dofs) to span.

    Returns:
        Z, shape (n, n − m), C-contiguous, with J_h[:, :n] Z = 0 and Zᵀ Z = I to rounding.

    Raises:
        ValueError: If n exceeds the columns of jh, or the rows are not fewer than the dofs.
    """
    m = jh.shape[0]
    if n > jh.shape[1]:
        raise ValueError("locked_nullspace_basis_nb: n exceeds the columns of J_h")
    locked = np.zeros(n, dtype=np.bool_)
    lock_row = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        count = 0
        last = -1
        for j in range(n):
            if jh[i, j] != 0.0:
                count += 1
                last = j
        if count == 1:
            locked[last] = True
            lock_row[i] = True
    free = np.empty(n, dtype=np.int64)
    n_free = 0
    for j in range(n):
        if not locked[j]:
            free[n_free] = j
            n_free += 1
    kept = np.empty(m, dtype=np.int64)
    n_kept = 0
    for i in range(m):
        if not lock_row[i]:
            kept[n_kept] = i
            n_kept += 1
    if n_kept >= n_free:
        raise ValueError("locked_nullspace_basis_nb: J_h needs fewer rows than free dofs")
    sub = np.empty((n_kept, n_free))
    for a in range(n_kept):
        for b in range(n_free):
            sub[a, b] = jh[kept[a], free[b]]
    sub_basis = nullspace_basis_nb(sub)
    basis = np.zeros((n, sub_basis.shape[1]))
    for b in range(n_free):
        for c in range(sub_basis.shape[1]):
            basis[free[b], c] = sub_basis[b, c]
    return basis


@numba.njit(cache=True, fastmath=_FASTMATH)
def _full_row_rank_solve(
    a: np.ndarray, e: np.ndarray, v: np.ndarray, rcond: float
) -> np.ndarray | None:
    """Aᵀ (A Aᵀ)⁻¹ [e, v] when A (k, r) has full row rank with every σ_i > rcond·σ_max.

    With G = A Aᵀ = L Lᵀ (Cholesky), σ_max² = λ_max(G) ≤ trace G and σ_min² = λ_min(G) ≥
    1 / trace G⁻¹ = 1 / ‖L⁻¹‖_F². If the bound ratio (1 / trace G⁻¹) / trace G exceeds rcond²,
    the truncated pseudo-inverse keeps every singular value and equals Aᵀ G⁻¹ exactly; the
    test is conservative (by at most a factor k²), so a doubtful case takes the SVD path, and
    so does a full-rank but ill-conditioned one (`_CHOLESKY_MIN_RATIO`).

    Returns:
        y (r, 2), or None when full rank is not proven.
    """
    k, r = a.shape
    if k > r:
        return None
    g = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            acc = 0.0
            for c in range(r):
                acc += a[i, c] * a[j, c]
            g[i, j] = acc
    trace = 0.0
    for i in range(k):
        trace += g[i, i]
    if not trace > 0.0:
        return None
    # Cholesky, lower triangle in place.
    for j in range(k):
        d = g[j, j]
        for c in range(j):
            d -= g[j, c] * g[j, c]
        if not d > 0.0:
            return None
        d = np.sqrt(d)
        g[j, j] = d
        for i in range(j + 1, k):
            acc = g[i, j]
            for c in range(j):
                acc -= g[i, c] * g[j, c]
            g[i, j] = acc / d
    # trace G⁻¹ = ‖L⁻¹‖_F²: invert L column by column (forward substitution on e_j).
    inv_trace = 0.0
    col = np.empty(k)
    for j in range(k):
        for i in range(k):
            if i < j:
                col[i] = 0.0
                continue
            acc = 1.0 if i == j else 0.0
            for c in range(j, i):
                acc -= g[i, c] * col[c]
            col[i] = acc / g[i, i]
            inv_trace += col[i] * col[i]
    if not (1.0 / inv_trace) > max(rcond * rcond, _CHOLESKY_MIN_RATIO) * trace:
        return None
    # w = G⁻¹ [e, v] by two triangular solves, then y = Aᵀ w.
    w = np.empty((k, 2))
    for t in range(2):
        rhs = e if t == 0 else v
        for i in range(k):
            acc = rhs[i]
            for c in range(i):
                acc -= g[i, c] * w[c, t]
            w[i, t] = acc / g[i, i]
        for i in range(k - 1, -1, -1):
            acc = w[i, t]
            for c in range(i + 1, k):
                acc -= g[c, i] * w[c, t]
            w[i, t] = acc / g[i, i]
    y = np.zeros((r, 2))
    for i in range(k):
        w0 = w[i, 0]
        w1 = w[i, 1]
        for c in range(r):
            y[c, 0] += a[i, c] * w0
            y[c, 1] += a[i, c] * w1
    return y


@numba.njit(cache=True, fastmath=_FASTMATH)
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
    Gram matrix (:func:`_full_row_rank_solve`, the usual case, a fraction of an SVD's cost).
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
    reduced = _matmul(task_jac, basis)
    fast = _full_row_rank_solve(reduced, scaled_error, task_velocity, rcond)
    if fast is not None:
        both = _matmul(basis, fast)
        return both[:, 0].copy(), both[:, 1].copy(), k
    u, s, vt = _svd_compact(reduced)
    rank = _rank(s, rcond)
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
    both = _matmul(basis, y)
    return both[:, 0].copy(), both[:, 1].copy(), rank


@numba.njit(cache=True, fastmath=_FASTMATH)
def gravity_feedforward_nb(
    basis: np.ndarray,
    motor_dofs: np.ndarray,
    bias: np.ndarray,
    passive_mask: np.ndarray,
    rcond: float,
) -> np.ndarray:
    """Motor torques τ solving Z[motor_dofs]ᵀ τ = Zᵀ c by truncated SVD (compiled reference).

    Static balance S τ + J_hᵀ λ = c projected onto null(J_h) drops the constraint forces λ.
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
    u, s, vt = _svd_compact(lhs)
    rank = _rank(s, rcond)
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


@numba.njit(cache=True, fastmath=_FASTMATH)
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


@numba.njit(cache=True)
def joint_pd_nb(
    kp: np.ndarray,
    kd: np.ndarray,
    q_des: np.ndarray,
    qdot_des: np.ndarray,
    elapsed: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    motor_qpos: np.ndarray,
    motor_dofs: np.ndarray,
    tau_ff: np.ndarray,
    gear: np.ndarray,
    ctrl_max: np.ndarray,
    ctrl: np.ndarray,
    tau: np.ndarray,
) -> bool:
    """Joint PD with feed-forward, converted to motor commands and clipped (every sim step).

    τ = K_p (qᵈ + q̇ᵈ t_e − q) + K_d (q̇ᵈ − q̇) + τ_ff, with t_e the time since the control tick
    set qᵈ (the PD holds the tick's reference moving at q̇ᵈ in between); then
    ctrl = clip(τ / gear, ±ctrl_max) and the applied joint torque gear × ctrl. The motors'
    angles and rates are read from the full state through their addresses (no gathered copies).

    Args:
        kp: Joint stiffness (nu,) [N·m/rad].
        kd: Joint damping (nu,) [N·m·s/rad].
        q_des: Position reference (nu,) [rad].
        qdot_des: Velocity reference (nu,) [rad/s].
        elapsed: Time since the control tick [s].
        qpos: The configuration (MjData.qpos).
        qvel: The velocities (MjData.qvel).
        motor_qpos: qpos address of each motor joint (nu,).
        motor_dofs: dof address of each motor joint (nu,).
        tau_ff: Feed-forward joint torque (nu,) [N·m].
        gear: Actuator gear ratios (nu,).
        ctrl_max: Motor command limits (nu,) [N·m motor side].
        ctrl: Output motor commands (nu,), written in place.
        tau: Output applied joint torques (nu,) [N·m], written in place.

    Returns:
        Whether any command was clipped.
    """
    saturated = False
    for i in range(q_des.shape[0]):
        torque = (kp[i] * (q_des[i] + qdot_des[i] * elapsed - qpos[motor_qpos[i]])
                  + kd[i] * (qdot_des[i] - qvel[motor_dofs[i]]) + tau_ff[i])
        command = torque / gear[i]
        if command > ctrl_max[i]:
            command = ctrl_max[i]
            saturated = True
        elif command < -ctrl_max[i]:
            command = -ctrl_max[i]
            saturated = True
        ctrl[i] = command
        tau[i] = command * gear[i]
    return saturated
