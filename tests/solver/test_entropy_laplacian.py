"""Positive Laplacian rows of maximum entropy, exact for quadratics (``_entropy_kernels``).

Exact facts used here:
- a row with weights w_j ≥ 0 and ∇²f_i = Σ_j w_j (f_j - f_i) has its Gershgorin disc, centre
  -Σ_j w_j and radius Σ_j w_j, in the closed left half-plane, so a Laplacian of such rows has
  no eigenvalue with positive real part (Gershgorin 1931);
- the row of largest entropy relative to the prior p under linear moment constraints is
  w_j = p_j exp(λ·m_j), λ the minimiser of the convex dual (Arroyo & Ortiz 2006).
"""

import numpy as np
import pytest
import scipy.linalg as la

from solver.box import Box
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators
from solver.particles import make_particles


def disordered(dim: int, nx: int, h_per_dx: float, noise: float = 0.3, seed: int = 0) -> Stencil:
    box = Box.periodic_cube(1.0, dim)
    particles = make_particles("perturbed", box, nx, noise=noise, seed=seed)
    return Stencil.build(particles.points, particles.volume, box, h_per_dx * particles.spacing, KERNELS["wendland_c2"])


def row_moments(stencil: Stencil, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Σ_j w_j (x_j - x_i) h and Σ_j w_j (x_j - x_i)⊗(x_j - x_i), per particle."""
    n = stencil.neighbours
    rows = np.repeat(np.arange(n.n_particles), np.diff(n.indptr))
    offset = -n.dx
    first = np.zeros((n.n_particles, n.dim))
    second = np.zeros((n.n_particles, n.dim, n.dim))
    np.add.at(first, rows, weights[:, None] * offset * stencil.h)
    np.add.at(second, rows, weights[:, None, None] * offset[:, :, None] * offset[:, None, :])
    return first, second


def numpy_entropy_row(offset: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """The NumPy twin: Newton's method with backtracking on the dual, in units of the largest offset."""
    scale = np.linalg.norm(offset, axis=1).max()
    d = offset / scale
    dim = d.shape[1]
    upper = [(a, b) for a in range(dim) for b in range(a, dim)]
    m = np.concatenate([d, np.stack([d[:, a] * d[:, b] for a, b in upper], axis=1)], axis=1)
    target = np.array([0.0] * dim + [2.0 if a == b else 0.0 for a, b in upper])
    p = prior * scale**2
    lam = np.zeros(m.shape[1])

    def dual(x):
        return (p * np.exp(m @ x)).sum() - x @ target

    for _ in range(100):
        w = p * np.exp(m @ lam)
        gradient = m.T @ w - target
        if np.abs(gradient).max() < 1e-13:
            break
        step = -np.linalg.solve((m * w[:, None]).T @ m, gradient)
        length = 1.0
        while dual(lam + length * step) > dual(lam) + 1e-4 * length * (gradient @ step) and length > 1e-8:
            length *= 0.5
        lam = lam + length * step
    return p * np.exp(m @ lam) / scale**2


@pytest.mark.parametrize("dim, nx", [(2, 12), (3, 7)])
@pytest.mark.parametrize("h_per_dx", [0.75, 1.0])
def test_entropy_rows_are_positive_and_exact_for_quadratics(dim: int, nx: int, h_per_dx: float) -> None:
    stencil = disordered(dim, nx, h_per_dx)
    operators = make_operators(stencil, "corrected")
    n = stencil.neighbours
    rows = np.repeat(np.arange(n.n_particles), np.diff(n.indptr))
    weights = operators.laplacian_weights
    replaced = operators.laplacian_entropy
    assert replaced.sum() > 0.2 * n.n_particles
    assert np.all(weights[replaced[rows] & (n.r > 0)] >= 0.0)
    first, second = row_moments(stencil, weights)
    np.testing.assert_allclose(first[replaced], 0.0, atol=1e-10)
    np.testing.assert_allclose(second[replaced], np.broadcast_to(2.0 * np.eye(dim), second[replaced].shape), atol=1e-10)
    if h_per_dx == 1.0:
        # enough neighbours everywhere: every row is positive, and no eigenvalue grows
        assert operators.n_laplacian_negative == 0
        if dim == 2:
            eigenvalues = la.eigvals(operators.laplacian_matrix().toarray())
            assert eigenvalues.real.max() <= 1e-10 * np.abs(eigenvalues).max()
    else:
        # 4-6 neighbours in 1.5 dx cannot meet 5 (2D) or 9 (3D) moments with positive weights
        assert 0 < operators.n_laplacian_negative < 0.35 * n.n_particles


@pytest.mark.parametrize("dim, nx", [(2, 10), (3, 6)])
def test_compiled_entropy_rows_match_numpy_twin(dim: int, nx: int) -> None:
    stencil = disordered(dim, nx, 1.0)
    operators = make_operators(stencil, "corrected")
    standard = make_operators(stencil, "standard", eta=0.0)
    n = stencil.neighbours
    for i in np.flatnonzero(operators.laplacian_entropy)[:12]:
        pairs = np.arange(n.indptr[i], n.indptr[i + 1])
        pairs = pairs[n.r[pairs] > 0]
        twin = numpy_entropy_row(-n.dx[pairs], standard.laplacian_weights[pairs])
        np.testing.assert_allclose(operators.laplacian_weights[pairs], twin, rtol=1e-8, atol=1e-10 * twin.max())


@pytest.mark.parametrize("distribution, dim, nx", [("cartesian", 2, 12), ("cartesian", 3, 8), ("bcc", 3, 6)])
@pytest.mark.parametrize("h_per_dx", [0.75, 1.0, 1.6])
def test_ordered_particles_keep_the_fatehi_manzari_rows(distribution: str, dim: int, nx: int, h_per_dx: float) -> None:
    """Lattices have positive Fatehi–Manzari rows: the corrected operators there are unchanged."""
    box = Box.periodic_cube(1.0, dim)
    particles = make_particles(distribution, box, nx, seed=1)
    stencil = Stencil.build(particles.points, particles.volume, box, h_per_dx * particles.spacing, KERNELS["wendland_c2"])
    if stencil.kernel.cutoff(stencil.h) >= 0.5:
        pytest.skip("support beyond half the box")
    assert make_operators(stencil, "corrected").n_laplacian_entropy == 0
