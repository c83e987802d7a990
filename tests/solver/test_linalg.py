"""pyamg-preconditioned Krylov solvers on SPH Poisson and Helmholtz problems.

Exact solution of the periodic Poisson problem: ∇²φ = -5 sin x cos 2y on [0, 2π]² has
φ = sin x cos 2y (up to a constant, fixed here by a zero mean).
"""

import numpy as np
import pytest
import scipy.sparse as sp

from solver.box import Box
from solver.linalg import LinearSolver
from solver.operators import Stencil, make_operators
from solver.particles import make_particles

BOX = Box.periodic_cube(2 * np.pi, 2)


@pytest.fixture(scope="module")
def disordered() -> tuple[Stencil, np.ndarray]:
    particles = make_particles("perturbed", BOX, 48, noise=0.2, seed=5)
    stencil = Stencil.build(particles.points, particles.volume, BOX, 1.3 * particles.spacing, "wendland_c2")
    return stencil, particles.points


@pytest.mark.parametrize(("family", "method"), [("standard", "cg"), ("corrected", "bicgstab"), ("corrected", "gmres")])
def test_periodic_poisson_converges_fast_and_fixes_the_mean(disordered, family: str, method: str) -> None:
    stencil, points = disordered
    laplacian = make_operators(stencil, family).laplacian_matrix()
    exact = np.sin(points[:, 0]) * np.cos(2 * points[:, 1])
    rhs = -5.0 * exact + 0.3  # a constant the singular operator cannot produce
    solver = LinearSolver(method, singular=True, rtol=1e-10)
    solver.set_matrix(laplacian)
    phi, info = solver.solve(rhs)
    assert info.converged and info.rebuilt
    factor = info.residual ** (1.0 / info.iterations)
    assert factor < 0.45, f"convergence factor {factor:.2f} over {info.iterations} iterations"
    assert abs(phi.mean()) < 1e-12
    # the discrete solution approximates the exact one (standard: inconsistent on disorder)
    tolerance = 0.2 if family == "standard" else 0.02
    assert np.abs(phi - (exact - exact.mean())).max() < tolerance
    # L φ = rhs up to the constant the bordering removed
    defect = laplacian @ phi - rhs
    assert np.ptp(defect) < 1e-7 * np.abs(rhs).max()


def test_helmholtz_is_solved_and_the_hierarchy_is_reused(disordered) -> None:
    stencil, points = disordered
    laplacian = make_operators(stencil, "corrected").laplacian_matrix()
    rng = np.random.default_rng(2)
    solver = LinearSolver("bicgstab", rtol=1e-10)
    for step, dt_nu in enumerate([0.05, 0.051, 0.052]):
        matrix = _identity(laplacian.shape[0]) - dt_nu * laplacian
        solver.set_matrix(matrix)
        rhs = rng.normal(size=laplacian.shape[0])
        x, info = solver.solve(rhs)
        assert info.converged
        assert np.linalg.norm(matrix @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)
        assert info.rebuilt == (step == 0)
    assert solver.n_builds == 1


def test_rebuild_when_the_old_hierarchy_stops_converging_fast(disordered) -> None:
    stencil, _ = disordered
    laplacian = make_operators(stencil, "standard").laplacian_matrix()
    n = laplacian.shape[0]
    solver = LinearSolver("cg", rtol=1e-10, refresh_ratio=1.2)
    solver.set_matrix(_identity(n) - 0.001 * laplacian)
    solver.solve(np.ones(n) + np.arange(n) % 7)
    # a much stiffer matrix: the weakly-coupled hierarchy no longer fits it
    solver.set_matrix(_identity(n) - 10.0 * laplacian)
    _, info = solver.solve(np.arange(n) % 5 - 2.0)
    assert not info.rebuilt
    _, info = solver.solve(np.arange(n) % 3 - 1.0)
    assert info.rebuilt and solver.n_builds == 2


def test_unknown_names_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"unknown Krylov method 'minres' \(did you mean 'gmres'\?\); allowed: cg, gmres, bicgstab"):
        LinearSolver("minres")
    with pytest.raises(ValueError, match="unknown preconditioner 'ilu'"):
        LinearSolver("cg", preconditioner="ilu")


def _identity(n: int) -> sp.csr_matrix:
    return sp.identity(n, format="csr")


def test_a_stale_hierarchy_that_fails_is_rebuilt_and_the_solve_repeated(disordered) -> None:
    stencil, _ = disordered
    laplacian = make_operators(stencil, "standard").laplacian_matrix()
    n = laplacian.shape[0]
    solver = LinearSolver("cg", "ruge_stuben", rtol=1e-8, maxiter=12)
    solver.set_matrix(_identity(n) - 1e-5 * laplacian)
    solver.solve(np.ones(n))
    assert solver.n_builds == 1
    # far stiffer: the near-identity hierarchy cannot converge in 12 iterations
    solver.set_matrix(_identity(n) - 100.0 * laplacian)
    x, info = solver.solve(np.cos(np.arange(n)))
    assert info.rebuilt and info.converged and solver.n_builds == 2


@pytest.mark.parametrize("preconditioner", ["jacobi", "none", "ruge_stuben", "smoothed_aggregation", "lu"])
def test_every_preconditioner_solves_a_mild_helmholtz_problem(disordered, preconditioner: str) -> None:
    stencil, _ = disordered
    laplacian = make_operators(stencil, "corrected").laplacian_matrix()
    matrix = _identity(laplacian.shape[0]) - 0.002 * laplacian
    solver = LinearSolver("bicgstab", preconditioner, rtol=1e-10)
    solver.set_matrix(matrix)
    rhs = np.sin(np.arange(laplacian.shape[0]))
    x, info = solver.solve(rhs)
    assert info.converged and np.linalg.norm(matrix @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)
    if preconditioner == "jacobi":
        assert info.iterations <= 15


@pytest.mark.parametrize("family", ["standard", "corrected"])
def test_the_flow_models_poisson_preconditioners_converge_fast(disordered, family: str) -> None:
    from solver.flow.model import poisson_solver

    stencil, points = disordered
    laplacian = make_operators(stencil, family).laplacian_matrix()
    method = "cg" if family == "standard" else "bicgstab"
    solver = poisson_solver(method, 1e-10)
    solver.set_matrix(laplacian)
    rhs = -5.0 * np.sin(points[:, 0]) * np.cos(2 * points[:, 1]) + 0.3
    phi, info = solver.solve(rhs)
    assert info.converged
    factor = info.residual ** (1.0 / info.iterations)
    assert factor < 0.3, f"convergence factor {factor:.2f} over {info.iterations} iterations"
    assert np.ptp(laplacian @ phi - rhs) < 1e-7 * np.abs(rhs).max()


def test_an_unknown_cycle_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown cycle 'F'"):
        LinearSolver("cg", cycle="F")


@pytest.mark.parametrize("method, preconditioner", [("cg", "ruge_stuben"), ("bicgstab", "smoothed_aggregation"), ("cg", "none")])
def test_disconnected_regions_each_get_their_own_constant(disordered, method: str, preconditioner: str) -> None:
    """Two copies of a periodic Laplacian side by side: a two-dimensional null space, one constant per region."""
    import scipy.sparse as sp

    stencil, points = disordered
    laplacian = make_operators(stencil, "standard").laplacian_matrix()
    n = laplacian.shape[0]
    both = sp.block_diag([laplacian, laplacian], format="csr")
    regions = np.repeat([0, 1], n)
    field = np.sin(points[:, 0]) * np.cos(2 * points[:, 1])
    rhs = np.concatenate([laplacian @ field, 3.0 * (laplacian @ field)])
    solver = LinearSolver(method, preconditioner, rtol=1e-10, singular=True)
    solver.set_matrix(both, components=regions)
    x, info = solver.solve(rhs)
    assert info.converged
    assert np.linalg.norm(both @ x - rhs) <= 1e-8 * np.linalg.norm(rhs)
    assert abs(x[:n].mean()) < 1e-12 and abs(x[n:].mean()) < 1e-12
    assert np.allclose(x[n:], 3.0 * x[:n], atol=1e-7)
    # one constant for both regions cannot solve it: the second region's mean is left free
    single = LinearSolver(method, preconditioner, rtol=1e-10, singular=True, maxiter=100)
    single.set_matrix(both)
    _, single_info = single.solve(rhs + np.repeat([0.0, 1e-3], n))
    assert not single_info.converged


def test_fluid_regions_do_not_join_through_weak_links() -> None:
    """Two path-graph Laplacians joined by one pair of weight 1e-3 (below WEAK_LINK) are two regions; at 0.1, one."""
    import scipy.sparse as sp

    from solver.flow.model import WEAK_LINK, fluid_regions

    def joined(weight: float) -> sp.csr_matrix:
        n = 6
        matrix = sp.lil_matrix((2 * n, 2 * n))
        for block in (0, n):
            for i in range(block, block + n - 1):
                matrix[i, i + 1] = matrix[i + 1, i] = 1.0
        matrix[n - 1, n] = matrix[n, n - 1] = weight
        matrix = matrix.tocsr()
        return (matrix - sp.diags(np.asarray(matrix.sum(axis=1)).ravel())).tocsr()

    assert WEAK_LINK > 1e-3
    count, regions = fluid_regions(joined(1e-3))
    assert count == 2 and len(set(regions[:6])) == 1 and regions[0] != regions[-1]
    assert fluid_regions(joined(0.1))[0] == 1


def test_a_factorisation_restricted_to_kept_unknowns_is_the_inverse_schur_complement() -> None:
    """r ↦ (A⁻¹ [r; 0])_kept equals S⁻¹ r, S = A_kk - A_kd A_dd⁻¹ A_dk (the block inverse formula), on a small dense case."""
    from solver.linalg.krylov import FactorizedPreconditioner, restricted_preconditioner

    rng = np.random.default_rng(2)
    n = 12
    matrix = sp.csr_matrix(np.eye(n) * 4 + rng.normal(scale=0.5, size=(n, n)))
    kept, dropped = np.array([0, 2, 3, 5, 6, 7, 9, 10, 11]), np.array([1, 4, 8])
    restricted = restricted_preconditioner(FactorizedPreconditioner(matrix).aspreconditioner(), kept)
    dense = matrix.toarray()
    schur = dense[np.ix_(kept, kept)] - dense[np.ix_(kept, dropped)] @ np.linalg.solve(dense[np.ix_(dropped, dropped)], dense[np.ix_(dropped, kept)])
    vector = rng.normal(size=kept.size)
    assert np.allclose(restricted @ vector, np.linalg.solve(schur, vector), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("method", "preconditioner"), [("gmres", "lu"), ("bicgstab", "ruge_stuben"), ("cg", "ruge_stuben")])
def test_kept_unknowns_reuse_the_hierarchy_for_a_smaller_matrix(disordered, method: str, preconditioner: str) -> None:
    """Dropping 1 % of the unknowns, in one spot (a deposit voxel), keeps the hierarchy; the solve converges in a few more iterations."""
    stencil, points = disordered
    family = "standard" if method == "cg" else "corrected"
    laplacian = make_operators(stencil, family).laplacian_matrix()
    n = laplacian.shape[0]
    matrix = (_identity(n) - 2.0 * laplacian).tocsr()
    solver = LinearSolver(method, preconditioner, rtol=1e-10, refresh_ratio=4.0)
    solver.set_matrix(matrix)
    rhs = np.cos(np.arange(n))
    _, first = solver.solve(rhs)
    spot = np.argsort(np.linalg.norm(points - points[0], axis=1))[: n // 100]
    kept = np.setdiff1d(np.arange(n), spot)
    smaller = matrix[kept][:, kept].tocsr()  # the dropped unknowns held at zero: a Dirichlet change of those rows' neighbours
    solver.keep_unknowns(kept)
    solver.set_matrix(smaller)
    x, info = solver.solve(rhs[kept])
    assert info.converged and not info.rebuilt and solver.n_builds == 1
    assert np.linalg.norm(smaller @ x - rhs[kept]) <= 1e-9 * np.linalg.norm(rhs[kept])
    diagonal = LinearSolver(method, "jacobi", rtol=1e-10, maxiter=2000)
    diagonal.set_matrix(smaller)
    _, scaled = diagonal.solve(rhs[kept])
    assert info.iterations <= first.iterations + 12 and info.iterations < scaled.iterations / 3
    if preconditioner == "lu":
        assert first.iterations == 1  # refinement with the matrix's own factorisation
    with pytest.raises(ValueError, match="distinct indices"):
        solver.keep_unknowns(np.array([0, 0]))
