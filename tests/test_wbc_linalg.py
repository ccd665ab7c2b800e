"""The WBC's dense linear algebra against numpy/LAPACK: null-space bases, Jacobi SVD, reduction."""

import numpy as np
import pytest

from safewalk.wbc import linalg as la
from wbc_reference import nullspace_basis


def _orthonormal(rng: np.random.Generator, n: int, r: int) -> np.ndarray:
    return np.linalg.qr(rng.normal(size=(n, r)))[0]


def _with_singular_values(rng: np.random.Generator, rows: int, cols: int,
                          sigma: np.ndarray) -> np.ndarray:
    """A (rows, cols) matrix with exactly the singular values ``sigma``."""
    return (_orthonormal(rng, rows, sigma.size) * sigma) @ _orthonormal(rng, cols, sigma.size).T


def _closure(rng: np.random.Generator, rows: int, n: int, extra: int) -> np.ndarray:
    """Closure rows with two locked dofs (unit rows 3 and 17) and ``extra`` zero columns."""
    closure = rng.normal(size=(rows, n + extra))
    closure[:, n:] = 0.0
    for row, dof in ((0, 3), (1, 17)):
        closure[row] = 0.0
        closure[row, dof] = 1.0
    return closure


@pytest.mark.parametrize(("m", "n"), [(19, 32), (24, 32), (20, 32), (20, 38), (7, 20), (1, 2)])
def test_nullspace_basis_is_orthonormal_annihilated_and_equals_numpy_qr(m, n):
    rng = np.random.default_rng(m * n)
    jh = rng.normal(size=(m, n))
    z = la.nullspace_basis_nb(jh)
    assert z.shape == (n, n - m)
    assert z.flags.c_contiguous
    np.testing.assert_allclose(jh @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(n - m), atol=1e-12)
    projector = z @ z.T
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-12)
    # Same reflector signs as LAPACK: the very same basis, not just the same span.
    np.testing.assert_allclose(z, nullspace_basis(jh), atol=1e-10)


def test_nullspace_basis_skips_columns_that_are_already_reduced():
    # Rows e_0 and e_2 (and a row with zeros below the diagonal) need no reflection at all.
    jh = np.zeros((3, 6))
    jh[0, 0] = 1.0
    jh[1, 2] = -2.0
    jh[2, :3] = [0.5, 0.0, 1.0]
    jh[2, 5] = 3.0
    z = la.nullspace_basis_nb(jh)
    np.testing.assert_allclose(jh @ z, 0.0, atol=1e-14)
    np.testing.assert_allclose(z.T @ z, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(z @ z.T, nullspace_basis(jh) @ nullspace_basis(jh).T, atol=1e-14)


def test_nullspace_basis_with_a_dependent_row_still_annihilates():
    # Outside the contract (full row rank), but the basis must stay safe to project with.
    rng = np.random.default_rng(9)
    jh = rng.normal(size=(6, 12))
    jh[4] = 2.0 * jh[1] - jh[3]
    z = la.nullspace_basis_nb(jh)
    np.testing.assert_allclose(jh @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(6), atol=1e-12)


def test_nullspace_basis_rejects_too_many_rows():
    with pytest.raises(ValueError, match="fewer rows"):
        la.nullspace_basis_nb(np.ones((4, 4)))


@pytest.mark.parametrize("shape", [(11, 13), (6, 8), (12, 10), (7, 7), (1, 5), (5, 1)])
def test_jacobi_svd_matches_lapack(shape):
    rng = np.random.default_rng(sum(shape))
    x = rng.normal(size=shape)
    u, s, vt = la.svd_compact(x)
    size = min(shape)
    assert u.shape == (shape[0], size) and vt.shape == (size, shape[1])
    np.testing.assert_allclose(s, np.linalg.svd(x, compute_uv=False), rtol=1e-12)
    np.testing.assert_allclose((u * s) @ vt, x, atol=1e-13)
    np.testing.assert_allclose(u.T @ u, np.eye(size), atol=1e-13)
    np.testing.assert_allclose(vt @ vt.T, np.eye(size), atol=1e-13)


def test_jacobi_svd_keeps_tiny_singular_values_accurate():
    # Graded spectrum like the double-support feed-forward (a ~1e-9 internal mode).
    rng = np.random.default_rng(3)
    sigma = np.array([2.0, 1.0, 0.3, 1e-3, 1e-6, 1e-9])
    u, s, vt = la.svd_compact(_with_singular_values(rng, 12, 6, sigma))
    np.testing.assert_allclose(s, sigma, rtol=1e-6)
    # An exactly rank-deficient matrix: the zero singular value gets zero vectors.
    x = np.zeros((3, 4))
    x[0, 1] = 2.0
    x[2, 3] = -1.0
    u, s, vt = la.svd_compact(x)
    np.testing.assert_allclose(s, [2.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose((u * s) @ vt, x, atol=1e-15)


@pytest.mark.parametrize(("m", "p", "n"), [(19, 1, 32), (14, 6, 32), (19, 3, 38), (2, 2, 7)])
def test_nullspace_reduce_spans_null_of_stacked_rows(m, p, n):
    rng = np.random.default_rng(m + p + n)
    jh, rows = rng.normal(size=(m, n)), rng.normal(size=(p, n))
    reduced = la.nullspace_reduce_nb(la.nullspace_basis_nb(jh), rows)
    assert reduced.shape == (n, n - m - p)
    np.testing.assert_allclose(np.vstack((jh, rows)) @ reduced, 0.0, atol=1e-12)
    np.testing.assert_allclose(reduced.T @ reduced, np.eye(n - m - p), atol=1e-12)
    # Same projector as a fresh QR of the stack: the same subspace, not just a subspace of it.
    direct = nullspace_basis(np.vstack((jh, rows)))
    np.testing.assert_allclose(reduced @ reduced.T, direct @ direct.T, atol=1e-12)


def test_nullspace_reduce_rejects_mismatched_rows():
    with pytest.raises(ValueError, match="fewer columns"):
        la.nullspace_reduce_nb(la.nullspace_basis_nb(np.eye(2, 6)), np.ones((1, 5)))


def test_locked_nullspace_basis_spans_the_null_space_of_the_whole_matrix():
    n = 32
    jh = _closure(np.random.default_rng(9), 14, n, 6)
    z = la.locked_nullspace_basis_nb(jh, n)
    full = nullspace_basis(jh[:, :n])
    assert z.shape == full.shape
    np.testing.assert_allclose(jh[:, :n] @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(z.shape[1]), atol=1e-12)
    np.testing.assert_allclose(z @ z.T, full @ full.T, atol=1e-12)  # the same projector
    assert np.all(z[[3, 17]] == 0.0)  # the locked dofs never move
