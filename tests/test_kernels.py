import numpy as np
import pytest

from safewalk.wbc import kernels as nb
from safewalk.wbc import linalg as la
from wbc_reference import gravity_feedforward, nullspace_basis, projected_ik

# (constraint rows, task rows, nv): single and double support of the robot alone (nv 32), the
# scene with its extra joints (nv 38) and a few odd shapes, including more tasks than null dims.
IK_SHAPES = [(19, 11, 32), (24, 6, 32), (19, 11, 38), (5, 4, 12), (10, 9, 15), (1, 1, 2)]
FF_SHAPES = [(20, 32), (20, 38), (6, 10)]


def _orthonormal(rng: np.random.Generator, n: int, r: int) -> np.ndarray:
    return np.linalg.qr(rng.normal(size=(n, r)))[0]


def _with_singular_values(rng: np.random.Generator, rows: int, cols: int,
                          sigma: np.ndarray) -> np.ndarray:
    """A (rows, cols) matrix with exactly the singular values ``sigma``."""
    return (_orthonormal(rng, rows, sigma.size) * sigma) @ _orthonormal(rng, cols, sigma.size).T


def _motor_dofs(rng: np.random.Generator, n: int, nu: int) -> np.ndarray:
    return np.sort(rng.choice(n, size=nu, replace=False)).astype(np.int64)


@pytest.mark.parametrize(("m", "k", "n"), IK_SHAPES)
def test_projected_ik_matches_reference(m, k, n):
    rng = np.random.default_rng(100 * m + k)
    jh, task = rng.normal(size=(m, n)), rng.normal(size=(k, n))
    err, vel = rng.normal(size=k), rng.normal(size=k)
    dq, qdot, rank = nb.projected_ik_nb(task, la.nullspace_basis_nb(jh), err, vel, 1e-4)
    # The reference gets numpy's basis: the step must not depend on the basis. (k ≤ n − m
    # takes the Cholesky path, k > n − m the SVD path.)
    ref = projected_ik(task, nullspace_basis(jh), err, vel, rcond=1e-4)
    np.testing.assert_allclose(dq, ref.dq, atol=1e-9)
    np.testing.assert_allclose(qdot, ref.qdot, atol=1e-9)
    assert rank == ref.rank == min(k, n - m)


@pytest.mark.parametrize(("rcond", "expected_rank"), [(1e-2, 1), (1e-4, 2), (1e-6, 3)])
def test_projected_ik_truncates_like_reference(rcond, expected_rank):
    rng = np.random.default_rng(4)
    n, r = 32, 13
    z = _orthonormal(rng, n, r)
    # J_ξ Z gets the singular values [1, 1e-3, 1e-5]: the cut-off decides the rank.
    task = _with_singular_values(rng, 3, r, np.array([1.0, 1e-3, 1e-5])) @ z.T
    err, vel = rng.normal(size=3), rng.normal(size=3)
    dq, qdot, rank = nb.projected_ik_nb(task, np.ascontiguousarray(z), err, vel, rcond)
    ref = projected_ik(task, z, err, vel, rcond=rcond)
    assert rank == ref.rank == expected_rank
    # Dropped directions would amplify e by 1/σ; the kept ones are ≤ 1e5 × |e| here.
    np.testing.assert_allclose(dq, ref.dq, atol=1e-9 * max(1.0, np.abs(ref.dq).max()))
    np.testing.assert_allclose(qdot, ref.qdot, atol=1e-9 * max(1.0, np.abs(ref.qdot).max()))


def test_projected_ik_drops_duplicated_and_conflicting_rows():
    rng = np.random.default_rng(5)
    jh = rng.normal(size=(19, 32))
    task = rng.normal(size=(11, 32))
    task[7] = task[2]  # the same output twice with conflicting targets
    err, vel = rng.normal(size=11), rng.normal(size=11)
    z = la.nullspace_basis_nb(jh)
    dq, qdot, rank = nb.projected_ik_nb(task, z, err, vel, 1e-4)
    ref = projected_ik(task, z, err, vel, rcond=1e-4)
    assert rank == ref.rank == 10
    np.testing.assert_allclose(dq, ref.dq, atol=1e-9)
    np.testing.assert_allclose(qdot, ref.qdot, atol=1e-9)
    np.testing.assert_allclose(jh @ dq, 0.0, atol=1e-10)
    # The conflicting pair is met in the mean, the other tasks exactly.
    achieved = task @ dq
    assert achieved[2] == pytest.approx(0.5 * (err[2] + err[7]), abs=1e-9)
    others = np.delete(np.arange(11), [2, 7])
    np.testing.assert_allclose(achieved[others], err[others], atol=1e-9)


def test_projected_ik_without_any_task_motion_is_zero():
    z = la.nullspace_basis_nb(np.eye(3, 6))
    task = np.zeros((2, 6))
    task[:, :3] = 1.0  # acts only on frozen dofs
    dq, qdot, rank = nb.projected_ik_nb(task, z, np.ones(2), np.ones(2), 1e-4)
    assert rank == 0
    assert not dq.any() and not qdot.any()


def test_non_finite_matrices_raise_instead_of_truncating_to_zero():
    z = la.nullspace_basis_nb(np.eye(3, 6))
    task = np.ones((2, 6))
    task[1, 4] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        nb.projected_ik_nb(task, z, np.ones(2), np.ones(2), 1e-4)
    mask = np.zeros(2, dtype=np.bool_)
    with pytest.raises(ValueError, match="non-finite"):
        nb.gravity_feedforward_nb(np.full((6, 3), np.inf), np.array([0, 1], dtype=np.int64),
                                  np.ones(6), mask, 1e-6)


def test_projected_ik_rejects_mismatched_shapes():
    z = la.nullspace_basis_nb(np.eye(3, 6))
    with pytest.raises(ValueError, match="disagree"):
        nb.projected_ik_nb(np.ones((2, 5)), z, np.ones(2), np.ones(2), 1e-4)
    with pytest.raises(ValueError, match="disagree"):
        nb.projected_ik_nb(np.ones((2, 6)), z, np.ones(3), np.ones(2), 1e-4)


@pytest.mark.parametrize(("m", "n"), FF_SHAPES)
def test_gravity_feedforward_matches_lstsq(m, n):
    rng = np.random.default_rng(m + n)
    nu = min(10, n - m - 1)
    z = la.nullspace_basis_nb(rng.normal(size=(m, n)))
    dofs, bias = _motor_dofs(rng, n, nu), rng.normal(size=n)
    passive = np.zeros(nu, dtype=np.bool_)
    passive[nu // 2] = True
    for mask in (np.zeros(nu, dtype=np.bool_), passive):
        tau = nb.gravity_feedforward_nb(z, dofs, bias, mask, 1e-6)
        np.testing.assert_allclose(tau, gravity_feedforward(z, dofs, bias, mask, 1e-6),
                                   atol=1e-9)
    assert tau[nu // 2] == 0.0


def test_gravity_feedforward_recovers_balancing_torques():
    # Bias built from known motor torques plus constraint forces J_hᵀ λ.
    rng = np.random.default_rng(6)
    n, dofs = 32, _motor_dofs(rng, 32, 10)
    jh = rng.normal(size=(20, n))
    tau_true = rng.normal(size=10)
    bias = np.zeros(n)
    bias[dofs] = tau_true
    bias += jh.T @ rng.normal(size=20)
    mask = np.zeros(10, dtype=np.bool_)
    np.testing.assert_allclose(
        nb.gravity_feedforward_nb(la.nullspace_basis_nb(jh), dofs, bias, mask, 1e-6), tau_true,
        atol=1e-9)


@pytest.mark.parametrize(("rcond", "kept"), [(1e-6, 9), (1e-3, 8), (1e-10, 10)])
def test_gravity_feedforward_truncates_like_lstsq(rcond, kept):
    # Z[motor_dofs]ᵀ with a ~1e-9 internal mode (double support) and one at 1e-4.
    rng = np.random.default_rng(7)
    n, nu, r = 32, 10, 12
    dofs = _motor_dofs(rng, n, nu)
    sigma = np.array([3.0, 2.0, 1.5, 1.0, 0.8, 0.5, 0.3, 0.1, 1e-4, 1e-9])
    basis = rng.normal(size=(n, r))
    basis[dofs] = _with_singular_values(rng, r, nu, sigma).T
    bias = rng.normal(size=n)
    mask = np.zeros(nu, dtype=np.bool_)
    tau = nb.gravity_feedforward_nb(basis, dofs, bias, mask, rcond)
    ref = gravity_feedforward(basis, dofs, bias, mask, rcond)
    assert int(np.sum(sigma > rcond * sigma[0])) == kept
    # Keeping the 1e-9 mode amplifies rounding by 1e9: compare relative to that scale there.
    scale = 1.0 if kept < 10 else 1e-9 / np.finfo(float).eps
    np.testing.assert_allclose(tau, ref, atol=1e-9 * scale * max(1.0, np.abs(ref).max()))


def test_gravity_feedforward_rejects_bad_indices_and_shapes():
    z = la.nullspace_basis_nb(np.eye(3, 8))
    mask = np.zeros(2, dtype=np.bool_)
    with pytest.raises(ValueError, match="out of range"):
        nb.gravity_feedforward_nb(z, np.array([1, 8], dtype=np.int64), np.ones(8), mask, 1e-6)
    with pytest.raises(ValueError, match="disagree"):
        nb.gravity_feedforward_nb(z, np.array([1, 2], dtype=np.int64), np.ones(8),
                                  np.zeros(3, dtype=np.bool_), 1e-6)


def _tick_inputs(rng: np.random.Generator, n_closure: int, n_contact: int, k: int,
                 ff_rows: int) -> dict:
    """A tick's inputs: closure rows with two locked dofs, contact rows, and 6 trailing columns
    outside the robot (the boxes' dofs: zero in every row, not part of the solve)."""
    n, extra, nu = 32, 6, 10
    passive = np.zeros(nu, dtype=np.bool_)
    passive[4] = True
    closure = rng.normal(size=(n_closure, n + extra))
    closure[:, n:] = 0.0
    for row, dof in ((0, 3), (1, 17)):  # locked joints: unit rows
        closure[row] = 0.0
        closure[row, dof] = 1.0
    contact = rng.normal(size=(n_contact, n + extra))
    contact[:, n:] = 0.0
    ff = rng.normal(size=(ff_rows, n + extra))
    ff[:, n:] = 0.0
    task = rng.normal(size=(k, n + extra))
    task[:, n:] = 0.0
    return {
        "jh": np.vstack((closure, contact)), "n_closure": n_closure, "task": task,
        "err": rng.normal(size=k), "vel": rng.normal(size=k), "ff_rows": ff,
        "dofs": _motor_dofs(rng, n, nu), "bias": rng.normal(size=n + extra),
        "passive": passive, "n": n,
    }


@pytest.mark.parametrize(("n_contact", "k", "ff_rows", "extends"),
                         [(5, 11, 1, True), (10, 6, 6, False)])
def test_wbc_solve_matches_parts_and_reference(n_contact, k, ff_rows, extends):
    x = _tick_inputs(np.random.default_rng(8), 14, n_contact, k, ff_rows)
    copies = {key: np.copy(value) for key, value in x.items()}
    n = x["n"]
    dq, qdot, rank, tau = nb.wbc_solve_nb(
        x["jh"], x["n_closure"], x["task"], x["err"], x["vel"], 1e-4, x["ff_rows"], extends,
        x["dofs"], x["bias"], x["passive"], 1e-6, n)
    for key, value in x.items():  # inputs untouched
        np.testing.assert_array_equal(value, copies[key])
    assert dq.shape == qdot.shape == (n,)
    # Against the numpy controller path: the whole stacks factorised at once over the robot's
    # dofs (the feed-forward set is the IK set plus ff_rows, or the closure plus ff_rows).
    jh = x["jh"][:, :n]
    ref = projected_ik(x["task"][:, :n], nullspace_basis(jh), x["err"], x["vel"], rcond=1e-4)
    base = jh if extends else jh[:x["n_closure"]]
    ff_jh = np.vstack((base, x["ff_rows"][:, :n]))
    tau_ref = gravity_feedforward(nullspace_basis(ff_jh), x["dofs"], x["bias"][:n],
                                  x["passive"], rcond=1e-6)
    np.testing.assert_allclose(dq, ref.dq, atol=1e-9)
    np.testing.assert_allclose(qdot, ref.qdot, atol=1e-9)
    assert rank == ref.rank
    np.testing.assert_allclose(tau, tau_ref, atol=1e-9)
    assert tau[4] == 0.0
