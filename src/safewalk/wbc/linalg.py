"""Small dense linear algebra for the whole-body controller, compiled with numba.

Matrix products that skip the zeros of sparse Jacobians, a one-sided Jacobi SVD (accurate small
singular values; LAPACK through numba costs ~16 µs of fixed overhead on a 12×10 matrix),
Householder null-space bases (whole, reduced by extra rows, or with locked joints taken out)
and a Cholesky solve of a full-row-rank system proven well conditioned. The conventions of
``safewalk.wbc.kernels`` hold: float64 inputs, fresh outputs, inputs untouched, shape errors
raised; a truncated pseudo-inverse keeps σ_i > rcond·σ_max, as ``np.linalg.lstsq`` does.
"""

from __future__ import annotations

import numba
import numpy as np

# Hard cap on Jacobi sweeps; the controller's matrices converge in 5–8.
_MAX_SWEEPS = 30
# Smallest proven λ_min/λ_max of a Gram matrix that the Cholesky path of the IK accepts: its
# solution's relative error grows like cond(G)·ε, so above cond 1e7 (σ ratio ≈ 3e3) it would
# leave the 1e-9 agreement with the SVD path; such a Jacobian takes the SVD path.
_CHOLESKY_MIN_RATIO = 1e-7


@numba.njit(cache=True)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


@numba.njit(cache=True)
def rank_at(s: np.ndarray, rcond: float) -> int:
    """Number of singular values kept, #{σ_i > rcond·σ_0} for σ sorted in descending order."""
    if s.size == 0:
        return 0
    cutoff = rcond * s[0]
    rank = 0
    while rank < s.size and s[rank] > cutoff:
        rank += 1
    return rank


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def svd_compact(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


@numba.njit(cache=True)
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


@numba.njit(cache=True)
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
    return matmul(basis, nullspace_basis_nb(matmul(rows[:, :n], basis)))


@numba.njit(cache=True)
def _unset_indices(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The indices where ``mask`` is False, in order, in the first k entries of a buffer; k."""
    indices = np.empty(mask.shape[0], dtype=np.int64)
    k = 0
    for i in range(mask.shape[0]):
        if not mask[i]:
            indices[k] = i
            k += 1
    return indices, k


@numba.njit(cache=True)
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
    free, n_free = _unset_indices(locked)
    kept, n_kept = _unset_indices(lock_row)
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


@numba.njit(cache=True)
def gram_cholesky(a: np.ndarray, rcond: float) -> np.ndarray | None:
    """Cholesky factor L of G = A Aᵀ when A (k, r) provably keeps every σ_i > rcond·σ_max.

    σ_max² = λ_max(G) ≤ trace G and σ_min² = λ_min(G) ≥ 1 / trace G⁻¹ = 1 / ‖L⁻¹‖_F². If the
    bound ratio (1 / trace G⁻¹) / trace G exceeds rcond², a truncated pseudo-inverse of A keeps
    every singular value, so the normal equations solve the same problem exactly. The test is
    conservative (by at most a factor k²): a doubtful case returns None for the SVD path, and so
    does a full-rank but ill-conditioned one (``_CHOLESKY_MIN_RATIO``).

    Returns:
        L (k, k), lower triangular (the upper part is garbage), or None.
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
    return g


@numba.njit(cache=True)
def cholesky_solve(factor: np.ndarray, b: np.ndarray) -> np.ndarray:
    """X with L Lᵀ x = b, L the lower triangle of ``factor`` (two triangular solves)."""
    k = b.shape[0]
    x = np.empty(k)
    for i in range(k):
        acc = b[i]
        for c in range(i):
            acc -= factor[i, c] * x[c]
        x[i] = acc / factor[i, i]
    for i in range(k - 1, -1, -1):
        acc = x[i]
        for c in range(i + 1, k):
            acc -= factor[c, i] * x[c]
        x[i] = acc / factor[i, i]
    return x


@numba.njit(cache=True)
def full_row_rank_solve(
    a: np.ndarray, e: np.ndarray, v: np.ndarray, rcond: float
) -> np.ndarray | None:
    """Aᵀ (A Aᵀ)⁻¹ [e, v] when A (k, r) provably keeps every σ_i > rcond·σ_max (else None).

    The minimum-norm solutions of A y = e and A y = v through `gram_cholesky`.

    Returns:
        y (r, 2), or None when full rank is not proven.
    """
    factor = gram_cholesky(a, rcond)
    if factor is None:
        return None
    w_e = cholesky_solve(factor, e)
    w_v = cholesky_solve(factor, v)
    k, r = a.shape
    y = np.zeros((r, 2))
    for i in range(k):
        for c in range(r):
            y[c, 0] += a[i, c] * w_e[i]
            y[c, 1] += a[i, c] * w_v[i]
    return y
