"""SPH operators: exactness of the corrected family, agreement of every form, NumPy references.

Exact solutions used here:
- the corrected gradient reproduces ∇(a·x + c) = a exactly;
- the corrected Laplacian reproduces ∇²(½ xᵀHx + g·x + c) = tr H exactly;
on any distribution whose correction tensors are well conditioned (Oger et al. 2007; Fatehi &
Manzari 2011).
"""

import numpy as np
import pytest

from solver.box import Box
from solver.operators import OPERATOR_FAMILIES, CorrectedOperators, Stencil, make_operators
from solver.particles import make_particles

KERNEL = "wendland_c2"
H_PER_DX = 1.3


def cloud(distribution: str, dim: int, nx: int, noise: float = 0.0, periodic: bool = False) -> Stencil:
    box = Box.periodic_cube(1.0, dim) if periodic else Box((0.0,) * dim, (1.0,) * dim)
    particles = make_particles(distribution, box, nx, noise=noise, seed=3)
    return Stencil.build(particles.points, particles.volume, box if periodic else None, H_PER_DX * particles.spacing, KERNEL)


CLOUDS = [
    ("perturbed", 2, 14, 0.2),
    ("quasi_ordered", 2, 14, 0.0),
    ("perturbed", 3, 7, 0.2),
    ("quasi_ordered", 3, 7, 0.0),
]



@pytest.fixture(params=CLOUDS, ids=lambda c: f"{c[0]}-{c[1]}d")
def irregular(request) -> tuple[Stencil, np.ndarray]:
    distribution, dim, nx, noise = request.param
    box = Box((0.0,) * dim, (1.0,) * dim)
    particles = make_particles(distribution, box, nx, noise=noise, seed=3)
    stencil = Stencil.build(particles.points, particles.volume, None, H_PER_DX * particles.spacing, KERNEL)
    return stencil, particles.points


def test_corrected_gradient_exact_for_linear_fields(irregular) -> None:
    stencil, points = irregular
    operators = CorrectedOperators(stencil)
    dim = points.shape[1]
    slope = np.array([0.7, -1.3, 0.4][:dim])
    f = points @ slope + 2.5
    trusted = ~operators.gradient_fallback
    assert trusted.mean() > 0.95
    gradient = operators.gradient(f)
    np.testing.assert_allclose(gradient[trusted], np.broadcast_to(slope, gradient[trusted].shape), atol=1e-10)
    matrices = operators.gradient_matrices()
    for axis in range(dim):
        np.testing.assert_allclose((matrices[axis] @ f)[trusted], slope[axis], atol=1e-10)
    u = np.stack([f, 2 * f, -f][:dim], axis=1)
    expected = slope @ np.array([1.0, 2.0, -1.0][:dim])
    np.testing.assert_allclose(operators.divergence(u)[trusted], expected, atol=1e-10)


def test_corrected_laplacian_exact_for_quadratic_fields(irregular) -> None:
    stencil, points = irregular
    operators = CorrectedOperators(stencil)
    dim = points.shape[1]
    hessian = np.array([[2.0, 0.6, -0.4], [0.6, -1.0, 0.3], [-0.4, 0.3, 0.5]])[:dim, :dim]
    slope = np.array([0.3, -0.8, 1.1][:dim])
    f = 0.5 * np.einsum("ia,ab,ib->i", points, hessian, points) + points @ slope - 1.0
    trusted = ~(operators.laplacian_fallback | operators.gradient_fallback)
    # every particle whose kernel support lies inside the cloud is trusted; next to the cloud's
    # free edge the one-sided rows have a non-negative diagonal and fall back (19-52 % of
    # these small clouds; no scene has a free edge: walls fill the support)
    support = stencil.h * 2.0
    inside = np.all((points > support) & (points < 1.0 - support), axis=1)
    assert inside.any() and trusted[inside].all()
    laplacian = operators.laplacian(f)
    np.testing.assert_allclose(laplacian[trusted], np.trace(hessian), atol=1e-9)
    np.testing.assert_allclose((operators.laplacian_matrix() @ f)[trusted], np.trace(hessian), atol=1e-9)


@pytest.mark.parametrize("family", OPERATOR_FAMILIES.names())
@pytest.mark.parametrize("dim", [2, 3])
def test_assembled_matrices_match_matrix_free(family: str, dim: int) -> None:
    stencil = cloud("perturbed", dim, 10 if dim == 2 else 6, noise=0.25, periodic=True)
    operators = make_operators(stencil, family)
    rng = np.random.default_rng(0)
    f = rng.normal(size=stencil.n_particles)
    u = rng.normal(size=(stencil.n_particles, dim))
    laplacian = operators.laplacian_matrix()
    assert laplacian.has_sorted_indices
    assert laplacian.nnz == stencil.neighbours.n_pairs + stencil.n_particles
    np.testing.assert_allclose(laplacian @ f, operators.laplacian(f), rtol=1e-12, atol=1e-9)
    gradient = np.stack([matrix @ f for matrix in operators.gradient_matrices()], axis=1)
    np.testing.assert_allclose(gradient, operators.gradient(f), rtol=1e-12, atol=1e-9)
    divergence = operators.divergence_matrix() @ u.T.ravel()
    np.testing.assert_allclose(divergence, operators.divergence(u), rtol=1e-12, atol=1e-9)
    # every operator annihilates constants, row by row
    np.testing.assert_allclose(laplacian @ np.ones(stencil.n_particles), 0.0, atol=1e-9)


def pair_rows(stencil: Stencil) -> tuple[np.ndarray, np.ndarray]:
    neighbours = stencil.neighbours
    rows = np.repeat(np.arange(neighbours.n_particles), np.diff(neighbours.indptr))
    return rows, neighbours.indices


def numpy_standard(stencil: Stencil, f: np.ndarray, eta: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Direct transcription of docs/design.md's standard gradient and Laplacian."""
    i, j = pair_rows(stencil)
    n = stencil.neighbours
    volume = stencil.volume[j]
    gradient = np.zeros((n.n_particles, n.dim))
    np.add.at(gradient, i, (f[j] - f[i])[:, None] * stencil.grad_w * volume[:, None])
    projection = np.einsum("ka,ka->k", n.dx, stencil.grad_w)
    terms = 2.0 * (f[i] - f[j]) * projection / (n.r**2 + (eta * stencil.h) ** 2) * volume
    return gradient, np.bincount(i, terms, n.n_particles)


def numpy_corrected(stencil: Stencil, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Direct transcription of docs/design.md's corrected gradient and Fatehi–Manzari Laplacian."""
    i, j = pair_rows(stencil)
    n = stencil.neighbours
    N, dim = n.n_particles, n.dim
    V = stencil.volume[j][:, None]
    gw, x = stencil.grad_w, n.dx
    e = x / n.r[:, None]
    M = np.zeros((N, dim, dim))
    np.add.at(M, i, np.einsum("ka,kb->kab", gw, -x) * V[:, :, None])
    L = np.linalg.inv(M)
    gradient = np.zeros((N, dim))
    np.add.at(gradient, i, np.einsum("kab,kb->ka", L[i], gw) * (V * (f[j] - f[i])[:, None]))
    A = np.zeros((N, dim, dim, dim))
    C = np.zeros((N, dim, dim, dim))
    E = np.zeros((N, dim, dim, dim, dim))
    np.add.at(A, i, np.einsum("kp,kq,ks->kpqs", e, e, gw) * V[:, :, None, None])
    np.add.at(C, i, np.einsum("kp,kq,ks->kpqs", x, x, gw) * V[:, :, None, None])
    np.add.at(E, i, np.einsum("kp,kq,ks,kt->kpqst", e, e, x, gw) * V[:, :, None, None, None])
    # T[m, n, c, d] = E[m, d, c, n] + A[m, a, n] L[a, b] C[c, d, b]
    T = np.einsum("imdcn->imncd", E) + np.einsum("iman,iab,icdb->imncd", A, L, C)
    pairs = [(m, m) for m in range(dim)] + [(m, k) for m in range(dim) for k in range(m + 1, dim)]
    K = np.zeros((N, len(pairs), len(pairs)))
    for row, (c, d) in enumerate(pairs):
        for col, (m, k) in enumerate(pairs):
            value = 0.5 * (T[:, m, k, c, d] + T[:, m, k, d, c])
            if m != k:
                value = value + 0.5 * (T[:, k, m, c, d] + T[:, k, m, d, c])
            K[:, row, col] = value
    rhs = np.array([-1.0 if c == d else 0.0 for c, d in pairs])
    b = np.linalg.solve(K, np.broadcast_to(rhs, (N, len(pairs)))[..., None])[..., 0]
    B = np.zeros((N, dim, dim))
    for col, (m, k) in enumerate(pairs):
        B[:, m, k] = B[:, k, m] = b[:, col]
    terms = 2.0 * V[:, 0] * np.einsum("kmn,km,kn->k", B[i], e, gw)
    bracket = (f[i] - f[j]) / n.r - np.einsum("ka,ka->k", e, gradient[i])
    return gradient, np.bincount(i, terms * bracket, N)


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_kernels_match_numpy_reference(dim: int) -> None:
    stencil = cloud("perturbed", dim, 9 if dim == 2 else 6, noise=0.3, periodic=True)
    rng = np.random.default_rng(1)
    f = rng.normal(size=stencil.n_particles)
    standard = make_operators(stencil, "standard")
    gradient, laplacian = numpy_standard(stencil, f)
    np.testing.assert_allclose(standard.gradient(f), gradient, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(standard.laplacian(f), laplacian, rtol=1e-11, atol=1e-9)
    corrected = make_operators(stencil, "corrected")
    assert corrected.n_gradient_fallback == corrected.n_laplacian_fallback == 0
    gradient, laplacian = numpy_corrected(stencil, f)
    np.testing.assert_allclose(corrected.gradient(f), gradient, rtol=1e-9, atol=1e-9)
    # rows with a negative Fatehi–Manzari weight are the entropy rows (their twin: test_entropy_laplacian.py)
    kept = ~corrected.laplacian_entropy
    assert kept.any()
    np.testing.assert_allclose(corrected.laplacian(f)[kept], laplacian[kept], rtol=1e-8, atol=1e-7)


def test_ill_conditioned_neighbourhoods_fall_back_and_are_counted() -> None:
    """Particles on a line: the 2D correction matrices are singular there."""
    line = np.stack([np.linspace(0.0, 1.0, 21), np.zeros(21)], axis=1)
    square = make_particles("cartesian", Box((2.0, 0.0), (3.0, 1.0)), 10).points
    points = np.concatenate([line, square])
    volume = np.full(points.shape[0], 0.01)
    stencil = Stencil.build(points, volume, None, 0.1 * H_PER_DX, KERNEL)
    operators = CorrectedOperators(stencil)
    on_line = np.arange(points.shape[0]) < line.shape[0]
    assert operators.gradient_fallback[on_line].all()
    assert operators.laplacian_fallback[on_line].all()
    assert not operators.gradient_fallback[~on_line].any()
    assert operators.n_gradient_fallback == line.shape[0]
    f = points[:, 0] ** 2
    assert np.all(np.isfinite(operators.laplacian(f)))
    assert np.all(np.isfinite(operators.gradient(f)))


def test_unknown_family_is_rejected() -> None:
    stencil = cloud("cartesian", 2, 8, periodic=True)
    with pytest.raises(ValueError, match="unknown operator family 'spectral'; allowed: standard, corrected"):
        make_operators(stencil, "spectral")


@pytest.mark.parametrize("family", OPERATOR_FAMILIES.names())
def test_coincident_particles_stay_finite(family: str) -> None:
    particles = make_particles("cartesian", Box.periodic_cube(1.0, 2), 12)
    points = np.concatenate([particles.points, particles.points[:1]])
    volume = np.full(points.shape[0], 1.0 / points.shape[0])
    stencil = Stencil.build(points, volume, Box.periodic_cube(1.0, 2), H_PER_DX / 12, KERNEL)
    assert np.any(stencil.neighbours.r == 0.0)
    operators = make_operators(stencil, family)
    f = np.sin(2 * np.pi * points[:, 0])
    assert np.all(np.isfinite(operators.laplacian(f)))
    assert np.all(np.isfinite(operators.gradient(f)))
