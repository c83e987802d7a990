"""The compiled stacked products of the flow model against scipy's CSR products.

Reference: for matrices G_a (∂_a) and L sharing one pattern, the gradient is (G_a f)_a, the
divergence Σ_a G_a u_a, the convection (u·∇)u_c = Σ_a u_a (G_a u_c + w_{a,c}), and the vector
Laplacian (L u_c)_c, all computed here with scipy.sparse and NumPy.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from solver.operators._stacked_kernels import make_stacked_kernels
from solver.operators.assembly import pair_matrix, shared_pattern


def _random_pattern(n: int, dim: int, seed: int):
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, n, size=6 * n)
    columns = rng.integers(0, n, size=6 * n)
    values = rng.normal(size=(6 * n, dim + 1))
    diagonal = rng.normal(size=(n, dim + 1))
    return rows, columns, values, diagonal


@pytest.mark.parametrize("dim", [2, 3])
def test_shared_pattern_sums_repeated_pairs_like_pair_matrix(dim: int) -> None:
    n = 50
    rows, columns, values, diagonal = _random_pattern(n, dim, seed=dim)
    indptr, indices, data = shared_pattern(rows, columns, values, diagonal, n)
    for c in range(dim + 1):
        stacked = sp.csr_matrix((data[:, c], indices, indptr), shape=(n, n))
        reference = pair_matrix(rows, columns, values[:, c], diagonal[:, c], n)
        assert abs(stacked - reference).max() < 1e-13


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("with_wall", [False, True])
def test_stacked_products_match_scipy(dim: int, with_wall: bool) -> None:
    n = 200
    rows, columns, values, diagonal = _random_pattern(n, dim, seed=10 + dim)
    indptr, indices, data = shared_pattern(rows, columns, values, diagonal, n)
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
