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
    operators = make_operators(disordered(dim, nx, h_per_dx), "corrected")
    stencil = operators.stencil  # widened where a row needed more neighbours
    n = stencil.neighbours
    rows = n.row_of_pairs()
    weights = operators.laplacian_weights
    replaced = operators.laplacian_entropy
    assert replaced.sum() > 0.2 * n.n_particles
    assert operators.n_laplacian_negative == 0
    assert np.all(weights[replaced[rows] & (n.r > 0)] >= 0.0)
    first, second = row_moments(stencil, weights)
    np.testing.assert_allclose(first[replaced], 0.0, atol=1e-10)
    np.testing.assert_allclose(second[replaced], np.broadcast_to(2.0 * np.eye(dim), second[replaced].shape), atol=1e-10)
    if h_per_dx == 1.0:
        # enough neighbours everywhere within the kernel's support
        assert operators.n_laplacian_widened == 0
    else:
        # 4-7 neighbours in 1.5 dx cannot meet 5 (2D) or 9 (3D) moments with positive weights
        assert 0 < operators.n_laplacian_widened < 0.35 * n.n_particles
    if dim == 2:
        # every row positive: no eigenvalue grows
        eigenvalues = la.eigvals(operators.laplacian_matrix().toarray())
        assert eigenvalues.real.max() <= 1e-10 * np.abs(eigenvalues).max()


@pytest.mark.parametrize("dim, nx", [(2, 12), (3, 7)])
def test_widened_rows_leave_the_other_rows_and_the_gradient_alone(dim: int, nx: int) -> None:
    stencil = disordered(dim, nx, 0.75)
    operators = make_operators(stencil, "corrected")
    plain = make_operators(stencil, "corrected", entropy_rows=False)
    wide, narrow = operators.stencil.neighbours, stencil.neighbours
    widened = operators.laplacian_widened
    assert widened.any()
    for i in range(stencil.n_particles):
        old = slice(narrow.indptr[i], narrow.indptr[i + 1])
        new = slice(wide.indptr[i], wide.indptr[i + 1])
        if not widened[i]:
            np.testing.assert_array_equal(wide.indices[new], narrow.indices[old])
            assert np.all(wide.r[new] < narrow.cutoff)
        else:
            assert set(narrow.indices[old]) < set(wide.indices[new])
            reach = operators.stencil.reach[i]
            assert np.all(wide.r[new] < reach * narrow.cutoff) and reach in (4 / 3, 5 / 3, 2.0)
    # the gradient does not change: its weights on the added pairs are zero
    f = np.sin(2.0 * np.pi * stencil.points[:, 0]) * np.cos(2.0 * np.pi * stencil.points[:, 1])
    np.testing.assert_allclose(operators.gradient(f), plain.gradient(f), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dim, nx, h_per_dx", [(2, 10, 1.0), (3, 6, 1.0), (2, 12, 0.75), (3, 7, 0.75)])
def test_compiled_entropy_rows_match_numpy_twin(dim: int, nx: int, h_per_dx: float) -> None:
    """Also on widened rows, whose prior is the standard weights of the kernel at their reach."""
    operators = make_operators(disordered(dim, nx, h_per_dx), "corrected")
    stencil = operators.stencil
    n = stencil.neighbours
    reach = np.ones(stencil.n_particles) if stencil.reach is None else stencil.reach
    chosen = np.flatnonzero(operators.laplacian_entropy & (reach > 1.0))[:8] if h_per_dx < 1 else np.flatnonzero(operators.laplacian_entropy)[:12]
    assert chosen.size > 0
    for i in chosen:
        pairs = np.arange(n.indptr[i], n.indptr[i + 1])
        pairs = pairs[n.r[pairs] > 0]
        grad_w = stencil.kernel.gradient(n.dx[pairs], n.r[pairs], reach[i] * stencil.h)
        prior = -2.0 * stencil.volume[n.indices[pairs]] * np.einsum("ka,ka->k", n.dx[pairs], grad_w) / n.r[pairs] ** 2
        twin = numpy_entropy_row(-n.dx[pairs], prior)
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


def test_widening_that_cannot_be_searched_leaves_the_rows_negative() -> None:
    """A stencil without positions, or a reach past half the periodic box, is not widened."""
    stencil = disordered(2, 12, 0.75)
    assert stencil.widened(np.array([0]), 100.0) is None  # past half the box
    bare = Stencil(stencil.neighbours, stencil.volume, stencil.grad_w, stencil.kernel, stencil.h)
    assert bare.widened(np.array([0]), 4.0 / 3.0) is None
    operators = make_operators(bare, "corrected")
    assert operators.n_laplacian_widened == 0 and operators.n_laplacian_negative > 0
    assert operators.stencil is bare


def test_used_rows_limit_the_widening_and_are_checked() -> None:
    stencil = disordered(2, 12, 0.75)
    everywhere = make_operators(stencil, "corrected")
    used = np.zeros(stencil.n_particles, dtype=bool)
    used[: stencil.n_particles // 2] = True
    half = make_operators(stencil, "corrected", used)
    assert 0 < half.n_laplacian_widened < everywhere.n_laplacian_widened
    assert not np.any(half.laplacian_widened & ~used)
    # the used rows are all positive; some of the others keep their negative weights
    assert not np.any(half.laplacian_negative & used) and np.any(half.laplacian_negative & ~used)
    with pytest.raises(ValueError, match="used_rows"):
        make_operators(stencil, "corrected", used[:-1])
