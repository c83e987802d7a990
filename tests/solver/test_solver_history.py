"""Initial guesses from earlier solutions, compiled smoothers and the block Jacobi-CG.

Exact facts used: a right-hand side in the span of earlier ones, b = Σ c_i b_i, has the exact
solution x = Σ c_i x_i, so the projected guess leaves a zero residual; Gauss–Seidel is a fixed
sequence of row updates, so two implementations agree to rounding.
"""

import numpy as np
import pyamg
import pytest
import scipy.sparse as sp

from solver.box import Box
from solver.flow.model import MAX_CLASSICAL_COMPLEXITY, pressure_poisson_solver
from solver.linalg import LinearSolver
from solver.linalg._smoothers import GaussSeidel
from solver.linalg.block_cg import BlockJacobiCG
from solver.linalg.history import SolutionHistory
from solver.operators import Stencil, make_operators
from solver.particles import make_particles


def _helmholtz(n: int = 40, coefficient: float = 2e-4) -> sp.csr_matrix:
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("perturbed", box, n, noise=0.1, seed=1)
    stencil = Stencil.build(particles.points, particles.volume, box, 1.3 * particles.spacing, "wendland_c2")
    laplacian = make_operators(stencil, "standard").laplacian_matrix()
    return (sp.identity(laplacian.shape[0], format="csr") - coefficient * laplacian).tocsr()


def test_a_right_hand_side_in_the_span_of_earlier_ones_is_guessed_exactly() -> None:
    matrix = _helmholtz()
    rng = np.random.default_rng(0)
    history = SolutionHistory(3)
    assert history.guess(np.ones(matrix.shape[0])) is None
    solutions = [rng.normal(size=matrix.shape[0]) for _ in range(3)]
    for x in solutions:
        history.add(x, matrix @ x)
    rhs = matrix @ (2.0 * solutions[2] - 0.5 * solutions[1] + 0.25 * solutions[0])
    guess, residual = history.guess(rhs)
    assert residual <= 1e-10 * np.linalg.norm(rhs)
    np.testing.assert_allclose(guess, 2.0 * solutions[2] - 0.5 * solutions[1] + 0.25 * solutions[0], atol=1e-9)
    history.clear()
    assert len(history) == 0 and history.guess(rhs) is None


def test_the_history_keeps_only_the_last_solutions() -> None:
    matrix = _helmholtz()
    rng = np.random.default_rng(1)
    history = SolutionHistory(2)
    solutions = [rng.normal(size=matrix.shape[0]) for _ in range(4)]
    for x in solutions:
        history.add(x, matrix @ x)
    assert len(history) == 2
    # the last two span the guess; the first does not
    _, residual = history.guess(matrix @ (solutions[3] - solutions[2]))
    assert residual <= 1e-10 * np.linalg.norm(matrix @ (solutions[3] - solutions[2]))
    _, residual = history.guess(matrix @ solutions[0])
    assert residual > 0.1 * np.linalg.norm(matrix @ solutions[0])


def test_slowly_changing_right_hand_sides_need_fewer_iterations_with_a_history() -> None:
    """b(t) = sin(2πx + t) + t cos(2πy): smooth in t, so extrapolated guesses are close."""
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("perturbed", box, 48, noise=0.2, seed=4)
    stencil = Stencil.build(particles.points, particles.volume, box, 1.3 * particles.spacing, "wendland_c2")
    laplacian = make_operators(stencil, "corrected").laplacian_matrix()
    x, y = particles.points.T
    counts = {}
    for history in (0, 4):
        solver = LinearSolver("bicgstab", "smoothed_aggregation", singular=True, rtol=1e-8, history=history)
        solver.set_matrix(laplacian)
        guess = None
        iterations = []
        for t in np.linspace(0.0, 0.2, 12):
            solution, info = solver.solve(np.sin(2 * np.pi * x + t) + t * np.cos(2 * np.pi * y), x0=guess)
            assert info.converged
            guess = solution
            iterations.append(info.iterations)
        counts[history] = sum(iterations[4:])
        # guesses close to the solution must not look like a worn-out hierarchy
        assert solver.n_builds == 1
    assert counts[4] <= 0.5 * counts[0], counts


@pytest.mark.parametrize("sweep", ["forward", "backward"])
def test_compiled_gauss_seidel_matches_pyamg(sweep: str) -> None:
    matrix = _helmholtz(30, coefficient=1e-3)
    rng = np.random.default_rng(2)
    b, x = rng.normal(size=matrix.shape[0]), rng.normal(size=matrix.shape[0])
    expected = x.copy()
    pyamg.relaxation.relaxation.gauss_seidel(matrix, expected, b, iterations=1, sweep=sweep)
    GaussSeidel(matrix, sweep)(matrix, x, b)
    np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="unknown sweep 'symmetric'"):
        GaussSeidel(matrix, "symmetric")


def test_block_jacobi_cg_solves_every_column_with_the_cg_convergence_factor() -> None:
    """Symmetric Helmholtz matrix: each column to rtol 1e-10, factor per iteration below 0.3."""
    n = 30
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, n)
    stencil = Stencil.build(particles.points, particles.volume, box, 1.3 * particles.spacing, "wendland_c2")
    matrix = (sp.identity(n * n, format="csr") - 2e-4 * make_operators(stencil, "standard").laplacian_matrix()).tocsr()
    assert abs(matrix - matrix.T).max() < 1e-12
    rng = np.random.default_rng(5)
    rhs = np.column_stack([rng.normal(size=n * n), np.zeros(n * n), rng.normal(size=n * n)])
    solver = BlockJacobiCG(lambda block: np.ascontiguousarray((matrix @ block.T).T), matrix.diagonal(), rtol=1e-10)
    solution, info = solver.solve(rhs, np.zeros_like(rhs))
    assert info.converged
    for column in (0, 2):
        assert np.linalg.norm(matrix @ solution[:, column] - rhs[:, column]) <= 1e-9 * np.linalg.norm(rhs[:, column])
    np.testing.assert_array_equal(solution[:, 1], 0.0)
    factor = info.residual ** (1.0 / (info.iterations / 2))
    assert factor < 0.3, f"convergence factor {factor:.2f}"


@pytest.mark.parametrize(("h_per_dx", "expected"), [(0.75, "smoothed_aggregation"), (1.3, "ruge_stuben")])
def test_classical_amg_is_replaced_where_it_coarsens_red_black(h_per_dx: float, expected: str) -> None:
    """h = 0.75 dx: a five-point-like stencil, classical operator complexity about 2.5."""
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, 64)
    stencil = Stencil.build(particles.points, particles.volume, box, h_per_dx * particles.spacing, "wendland_c2")
    laplacian = make_operators(stencil, "corrected").laplacian_matrix()
    solver = pressure_poisson_solver(laplacian, True, 1e-8)
    assert solver.preconditioner == expected
    assert solver.operator_complexity <= MAX_CLASSICAL_COMPLEXITY
