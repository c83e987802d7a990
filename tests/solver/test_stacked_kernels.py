"""The compiled stacked products of the flow model against scipy's CSR products.

Reference: for matrices G_a (∂_a) and L sharing one pattern, the gradient is (G_a f)_a, the
divergence Σ_a G_a u_a, the convection (u·∇)u_c = Σ_a u_a (G_a u_c + w_{a,c}), and the vector
Laplacian (L u_c)_c, all computed here with scipy.sparse and NumPy.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from solver.operators._stacked_kernels import make_stacked_kernels
from solver.operators.assembly import pair_matrix


def _random_pattern(n: int, dim: int, seed: int):
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, n, size=6 * n)
    columns = rng.integers(0, n, size=6 * n)
    values = rng.normal(size=(6 * n, dim + 1))
    diagonal = rng.normal(size=(n, dim + 1))
    return rows, columns, values, diagonal


def _shared_pattern(rows, columns, values, diagonal, n):
    """CSR arrays of dim + 1 matrices on one pattern: the same (rows, columns) give scipy the same structure."""
    matrices = [pair_matrix(rows, columns, values[:, c], diagonal[:, c], n) for c in range(values.shape[1])]
    return matrices[0].indptr, matrices[0].indices, np.stack([m.data for m in matrices], axis=1)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("with_wall", [False, True])
def test_stacked_products_match_scipy(dim: int, with_wall: bool) -> None:
    n = 200
    rows, columns, values, diagonal = _random_pattern(n, dim, seed=10 + dim)
    indptr, indices, data = _shared_pattern(rows, columns, values, diagonal, n)
    matrices = [sp.csr_matrix((data[:, c], indices, indptr), shape=(n, n)) for c in range(dim + 1)]
    laplacian, gradient = matrices[0], matrices[1:]
    pattern = (indptr.astype(np.uint32), indices.astype(np.uint32))
    weights, laplacian_values = np.ascontiguousarray(data[:, 1:]), np.ascontiguousarray(data[:, 0])
    kernels = make_stacked_kernels(dim)
    rng = np.random.default_rng(3)
    f, u = rng.normal(size=n), rng.normal(size=(n, dim))
    wall = rng.normal(size=(dim, n, dim)) if with_wall else np.zeros((0, 0, 0))

    expected_gradient = np.stack([g @ f for g in gradient], axis=1)
    np.testing.assert_allclose(kernels.gradient(*pattern, weights, f, np.empty((n, dim))), expected_gradient, atol=1e-12)
    expected_divergence = sum(gradient[a] @ u[:, a] for a in range(dim))
    np.testing.assert_allclose(kernels.divergence(*pattern, weights, u, np.empty(n)), expected_divergence, atol=1e-12)
    tensor = np.stack([np.stack([gradient[a] @ u[:, c] for c in range(dim)], axis=1) for a in range(dim)])  # [a, i, c]
    if with_wall:
        tensor = tensor + wall
    expected_convection = np.einsum("ia,aic->ic", u, tensor)
    np.testing.assert_allclose(kernels.convection(*pattern, weights, u, wall, np.empty((n, dim))), expected_convection, atol=1e-12)
    np.testing.assert_allclose(kernels.vector_product(*pattern, laplacian_values, u, np.empty((n, dim))), laplacian @ u, atol=1e-12)
    rows_block = np.ascontiguousarray(u.T)
    np.testing.assert_allclose(kernels.rows_product(*pattern, laplacian_values, rows_block, np.empty_like(rows_block)), (laplacian @ u).T, atol=1e-12)


def test_only_two_and_three_dimensions_have_kernels() -> None:
    with pytest.raises(ValueError, match="dim must be 2 or 3, got 4"):
        make_stacked_kernels(4)


def test_assemble_stacked_matches_the_stacked_assembly_and_the_tensor_gradient_the_products() -> None:
    """assemble_stacked == assemble_with_diagonal's components; ∇f of columns == (G_a f_m)."""
    from solver.box import Box
    from solver.operators import Stencil, make_operators
    from solver.operators._pair_kernels import assemble_stacked, assemble_with_diagonal
    from solver.particles import make_particles

    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("perturbed", box, 20, noise=0.2, seed=3)
    stencil = Stencil.build(particles.points, particles.volume, box, 1.3 * particles.spacing, "wendland_c2")
    operators = make_operators(stencil, "corrected")
    indptr, indices = stencil.neighbours.indptr, stencil.neighbours.indices
    row_ptr, columns, laplacian, gradient = assemble_stacked(indptr, indices, operators.laplacian_weights, operators.gradient_weights)
    reference_ptr, reference_columns, reference = assemble_with_diagonal(
        indptr, indices, np.column_stack([operators.laplacian_weights, operators.gradient_weights])
    )
    np.testing.assert_array_equal(row_ptr, reference_ptr)
    np.testing.assert_array_equal(columns, reference_columns)
    np.testing.assert_allclose(laplacian, reference[0], atol=1e-12)
    np.testing.assert_allclose(gradient, reference[1:].T, atol=1e-12)
    n = stencil.n_particles
    f = np.random.default_rng(0).normal(size=(n, 3))
    tensor = make_stacked_kernels(2).tensor_gradient(row_ptr.astype(np.uint32), columns.astype(np.uint32), gradient, f, np.empty((n, 3, 2)))
    for a in range(2):
        matrix = sp.csr_matrix((reference[1 + a], reference_columns, reference_ptr), shape=(n, n))
        np.testing.assert_allclose(tensor[:, :, a], matrix @ f, atol=1e-10)
