"""The numpy WBC reference (the oracle of test_kernels.py) against first principles."""

import numpy as np
import pytest

from wbc_reference import gravity_feedforward, nullspace_basis, projected_ik


def test_nullspace_basis_is_orthonormal_and_annihilated():
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(7, 20))
    z = nullspace_basis(jac)
    assert z.shape == (20, 13)
    np.testing.assert_allclose(jac @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(13), atol=1e-12)
    projector = z @ z.T
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-12)


def test_projected_ik_matches_constrained_least_norm_solution():
    rng = np.random.default_rng(1)
    constraints = rng.normal(size=(5, 12))
    tasks = rng.normal(size=(4, 12))
    error = rng.normal(size=4)
    velocity = rng.normal(size=4)
    sol = projected_ik(tasks, nullspace_basis(constraints), error, velocity)
    # The step satisfies the constraints to first order and the tasks exactly.
    np.testing.assert_allclose(constraints @ sol.dq, 0.0, atol=1e-10)
    np.testing.assert_allclose(tasks @ sol.dq, error, atol=1e-10)
    np.testing.assert_allclose(tasks @ sol.qdot, velocity, atol=1e-10)
    assert sol.rank == 4
    # Least norm: the KKT solution of min |dq|² s.t. both equalities.
    stacked = np.vstack((constraints, tasks))
    expected = np.linalg.pinv(stacked) @ np.concatenate((np.zeros(5), error))
    np.testing.assert_allclose(sol.dq, expected, atol=1e-10)


def test_projected_ik_drops_conflicting_direction():
    constraints = np.zeros((1, 3))
    constraints[0, 2] = 1.0  # dq_2 frozen
    tasks = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1e-9]])  # rows identical up to the frozen dof
    sol = projected_ik(tasks, nullspace_basis(constraints), np.array([0.1, -0.1]), np.zeros(2))
    assert sol.rank == 1
    assert np.all(np.isfinite(sol.dq))
    assert abs(sol.dq[0]) < 1e-9  # the conflicting demands cancel instead of exploding


def test_gravity_feedforward_balances_bias_in_nullspace():
    rng = np.random.default_rng(2)
    nv, motor_dofs = 10, np.array([1, 3, 4, 7])
    constraints = rng.normal(size=(6, nv))
    z = nullspace_basis(constraints)
    tau_true = rng.normal(size=4)
    lam = rng.normal(size=6)
    selection = np.zeros((nv, 4))
    selection[motor_dofs, np.arange(4)] = 1.0
    bias = selection @ tau_true + constraints.T @ lam
    tau = gravity_feedforward(z, motor_dofs, bias)
    np.testing.assert_allclose(tau, tau_true, atol=1e-9)
    passive = np.array([False, False, True, False])
    tau_passive = gravity_feedforward(z, motor_dofs, bias, passive_motors=passive)
    assert tau_passive[2] == 0.0
    np.testing.assert_allclose(tau_passive[[0, 1, 3]], tau_true[[0, 1, 3]], atol=1e-9)


@pytest.mark.parametrize("rcond", [1e-6, 1e-3])
def test_gravity_feedforward_is_finite_on_singular_system(rcond):
    z = np.zeros((6, 2))
    z[0, 0] = 1.0
    z[1, 1] = 1.0
    tau = gravity_feedforward(z, np.array([0, 1, 2]), np.ones(6), rcond=rcond)
    assert np.all(np.isfinite(tau))
