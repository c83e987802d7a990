"""LinearSolver's absolute floor: a right-hand side at rounding level against the field it belongs to."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from solver.linalg.krylov import LinearSolver


def _helmholtz(n: int = 200) -> sp.csr_matrix:
    laplacian = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csr")
    return (sp.identity(n, format="csr") - 0.1 * laplacian).tocsr()


def test_a_rounding_level_right_hand_side_is_solved_by_the_floor() -> None:
    """BiCGSTAB breaks down on a right-hand side of 1e-17 (no relative accuracy to reach); with the field's floor it is solved."""
    matrix = _helmholtz()
    rhs = 1e-17 * np.random.default_rng(0).standard_normal(matrix.shape[0])
    solver = LinearSolver("bicgstab", "jacobi", rtol=1e-8)
    solver.set_matrix(matrix)
    _, info = solver.solve(rhs, x0=np.zeros_like(rhs))
    assert not info.converged  # relative to its own size: the breakdown the floor is for
    solution, info = solver.solve(rhs, x0=np.zeros_like(rhs), atol=1e-14)
    assert info.converged and np.linalg.norm(matrix @ solution - rhs) <= 1e-14


def test_the_floor_changes_nothing_for_an_ordinary_right_hand_side() -> None:
    matrix = _helmholtz()
    rhs = np.random.default_rng(1).standard_normal(matrix.shape[0])
    solver = LinearSolver("bicgstab", "jacobi", rtol=1e-8)
    solver.set_matrix(matrix)
    plain, _ = solver.solve(rhs, x0=np.zeros_like(rhs))
    floored, info = solver.solve(rhs, x0=np.zeros_like(rhs), atol=1e-14 * np.linalg.norm(rhs))
    assert info.converged and np.array_equal(plain, floored)
