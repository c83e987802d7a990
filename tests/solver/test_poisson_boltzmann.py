"""The Poisson–Boltzmann solver on a planar double layer.

Problem: ∇²ψ = κ² f(ψ) in 0 < x < 1, periodic in y, ψ = ζ at x = 0 (charged wall), ψ'(1) = 0
(insulating wall). Exact solutions used here:
- nonlinear, semi-infinite: ψ = 4 artanh(tanh(ζ/4) e^{-κx}); on [0, 1] the half-slit solution
  from the first integral ψ'² = 2κ²(cosh ψ - cosh ψ(1)) (``slit_potential``);
- Debye–Hückel: ψ = ζ cosh(κ(1 - x)) / cosh κ (→ ζ e^{-κx} for κ ≫ 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.box import Box
from solver.electrostatics import PB_MODELS, ChargedSurfaces, PoissonBoltzmann, gouy_chapman, make_model, slit_potential
from solver.operators import Stencil, make_operators


def strip(nx: int, zeta: float, noise: float = 0.0, seed: int = 0, layers: int = 2, n_along: int = 5):
    """Cell-centred strip with ``layers`` wall layers on both sides; electrolyte jittered by noise·dx."""
    dx = 1.0 / nx
    i, j = np.meshgrid(np.arange(-layers, nx + layers), np.arange(n_along), indexing="ij")
    points = np.stack([(i.ravel() + 0.5) * dx, (j.ravel() + 0.5) * dx], axis=1)
    electrolyte = (i.ravel() >= 0) & (i.ravel() < nx)
    rng = np.random.default_rng(seed)
    points[electrolyte] += rng.uniform(-noise, noise, (int(electrolyte.sum()), 2)) * dx
    x = points[:, 0]
    distance = np.where(electrolyte, np.minimum(x, 1.0 - x), np.where(x < 0, -x, x - 1.0))
    charged = x < 0
    # mirror of an insulating particle: the electrolyte particle of the reflected lattice index
    row = i.ravel()
    mirrored = np.where(row >= nx, 2 * nx - 1 - row, row)
    mirror = (mirrored + layers) * n_along + j.ravel()
    surfaces = ChargedSurfaces(electrolyte, distance, np.where(charged, zeta, 0.0), charged, mirror)
    box = Box((-layers * dx, 0.0), (1.0 + layers * dx, n_along * dx), (False, True))
    stencil = Stencil.build(points, np.full(x.size, dx * dx), box, dx, "wendland_c2")
    return stencil, surfaces, x[electrolyte]


def test_reference_slit_matches_debye_huckel_and_gouy_chapman() -> None:
    """ζ cosh(κy)/cosh(κH) exactly for f = ψ; 4 artanh(tanh(ζ/4)e^{-κx}) when κH ≫ 1."""
    y = np.linspace(-1.0, 1.0, 41)
    for kappa, zeta in ((1.0, 1.0), (5.0, 10.0), (10.0, -4.0)):
        exact = zeta * np.cosh(kappa * y) / np.cosh(kappa)
        np.testing.assert_allclose(slit_potential(y, zeta, kappa, 1.0, "debye_huckel"), exact, atol=1e-12)
    x = np.linspace(0.01, 1.0, 50)
    for zeta in (1.0, 40.0, -40.0):
        np.testing.assert_allclose(slit_potential(1.0 - x, zeta, 100.0), gouy_chapman(x, zeta, 100.0), atol=1e-12)


def test_assembled_residual_matches_a_numpy_reference() -> None:
    """F_i = Σ_j a_ij (ψ_j - ψ_i) with ψ_j = ζ + (d_j/d_i)(ζ - ψ_i) (charged) or ψ_mirror (insulating) - κ² sinh ψ_i."""
    stencil, surfaces, _ = strip(8, 3.0, noise=0.2, seed=4)
    kappa = 4.0
    pb = PoissonBoltzmann(stencil, kappa, surfaces)
    psi = np.random.default_rng(1).uniform(0.0, 3.0, pb.n_electrolyte)
    full = np.zeros(stencil.n_particles)
    full[surfaces.electrolyte] = psi
    weights = make_operators(stencil, "corrected").laplacian_weights
    n = stencil.neighbours
    expected = []
    for i in np.flatnonzero(surfaces.electrolyte):
        total = 0.0
        for k in range(n.indptr[i], n.indptr[i + 1]):
            j = n.indices[k]
            if surfaces.electrolyte[j]:
                value = full[j]
            elif surfaces.charged[j]:
                value = surfaces.zeta[j] + surfaces.surface_distance[j] / surfaces.surface_distance[i] * (surfaces.zeta[j] - full[i])
            else:
                value = full[surfaces.mirror[j]]
            total += weights[k] * (value - full[i])
        expected.append(total - kappa**2 * math.sinh(full[i]))
    np.testing.assert_allclose(pb.residual(psi), expected, rtol=1e-12, atol=1e-9)


def test_newton_converges_quadratically_on_perturbed_particles() -> None:
    stencil, surfaces, _ = strip(60, 10.0, noise=0.15, seed=7)
    pb = PoissonBoltzmann(stencil, 10.0, surfaces, rtol=1e-13)
    psi, info = pb.solve()
    assert info.converged and info.iterations <= 10
    r = np.array(info.residuals)
    # once in the basin: r_{k+1} ≤ C r_k² with a modest C (linear convergence would give r_{k+1} ~ c r_k)
    tail = [(a, b) for a, b in zip(r[:-1], r[1:]) if a < 1e-2 and b > 1e-15]
    assert len(tail) >= 2, r
    assert all(b <= 50.0 * a * a for a, b in tail), r


def test_gouy_chapman_at_high_zeta_has_no_warning_and_bounded_iterations() -> None:
    """ψ = 4 artanh(tanh(ζ/4) e^{-κx}); RuntimeWarnings are errors (pyproject)."""
    for zeta, kappa in ((-40.0, 10.0), (40.0, 100.0), (-40.0, 100.0)):
        stencil, surfaces, x = strip(200, zeta)
        pb = PoissonBoltzmann(stencil, kappa, surfaces)
        psi, info = pb.solve()
        assert info.converged and info.iterations <= 30
        assert np.all(np.sign(psi) * np.sign(zeta) >= 0) and np.all(np.abs(psi) <= abs(zeta))
        far = kappa * x >= 2.0
        np.testing.assert_allclose(psi[far], gouy_chapman(x[far], zeta, kappa), atol=0.05 * abs(zeta))


def test_debye_huckel_matches_the_exponential() -> None:
    """f = ψ: ψ = ζ cosh(κ(1 - x))/cosh κ ≈ ζ e^{-κx}; second-order in dx."""
    errors = []
    for nx in (50, 100):
        stencil, surfaces, x = strip(nx, 2.0)
        psi, info = PoissonBoltzmann(stencil, 10.0, surfaces, model="debye_huckel").solve()
        # linear, but the Krylov solves are inexact (forcing η_k = ‖F_k‖ relative): a few steps
        assert info.converged and info.iterations <= 4
        errors.append(np.abs(psi - 2.0 * np.exp(-10.0 * x)).max())
    assert errors[1] <= 2e-3 * 2.0 and errors[0] / errors[1] >= 3.0, errors


def test_bikerman_reduces_to_nonlinear_and_crowding_lowers_the_charge() -> None:
    stencil, surfaces, x = strip(100, 10.0)
    plain = PoissonBoltzmann(stencil, 10.0, surfaces)
    psi, _ = plain.solve()
    zero = PoissonBoltzmann(stencil, 10.0, surfaces, model="bikerman", nu=0.0)
    psi0, _ = zero.solve()
    np.testing.assert_allclose(psi0, psi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(zero.charge_density(psi0), plain.charge_density(psi), rtol=1e-12, atol=1e-9)
    crowded = PoissonBoltzmann(stencil, 10.0, surfaces, model="bikerman", nu=0.2)
    psi_c, info = crowded.solve()
    assert info.converged
    near = x < 0.05
    assert np.all(np.abs(crowded.charge_density(psi_c))[near] < np.abs(plain.charge_density(psi))[near])
    # crowding thickens the layer: the potential reaches farther
    assert np.all(psi_c[x > 0.1] > psi[x > 0.1])
    # and it agrees with its own 1-D solution
    measured = 10.0 * x >= 0.3
    np.testing.assert_allclose(psi_c[measured], slit_potential(1.0 - x[measured], 10.0, 10.0, 1.0, "bikerman", 0.2), atol=0.05)


def test_warm_start_after_a_small_change_takes_fewer_steps() -> None:
    stencil, surfaces, _ = strip(100, 40.0)
    psi, cold = PoissonBoltzmann(stencil, 10.0, surfaces).solve()
    nudged = ChargedSurfaces(surfaces.electrolyte, surfaces.surface_distance, surfaces.zeta * 1.001, surfaces.charged, surfaces.mirror)
    _, nudged_cold = PoissonBoltzmann(stencil, 10.0, nudged).solve()
    _, warm = PoissonBoltzmann(stencil, 10.0, nudged).solve(guess=psi)
    _, again = PoissonBoltzmann(stencil, 10.0, surfaces).solve(guess=psi)
    assert warm.converged and nudged_cold.converged
    assert warm.iterations < nudged_cold.iterations and warm.linear_iterations < nudged_cold.linear_iterations
    assert again.converged and again.iterations == 0


def test_a_newton_that_cannot_converge_returns_converged_false() -> None:
    stencil, surfaces, _ = strip(50, 40.0)
    psi, info = PoissonBoltzmann(stencil, 10.0, surfaces, max_iterations=1).solve()
    assert not info.converged and info.iterations == 1 and np.all(np.isfinite(psi))


def test_boundary_values_and_models() -> None:
    stencil, surfaces, _ = strip(20, 1.5)
    pb = PoissonBoltzmann(stencil, 5.0, surfaces)
    psi, _ = pb.solve()
    values = pb.boundary_values(psi)
    assert np.all(values[surfaces.charged] == 1.5)
    np.testing.assert_array_equal(values[surfaces.insulating], values[surfaces.mirror[surfaces.insulating]])
    assert PB_MODELS.names() == ["nonlinear", "debye_huckel", "bikerman"]
    psi = np.linspace(-40.0, 40.0, 81)
    for name in PB_MODELS:
        model = make_model(name, 0.5)
        h = 1e-6
        np.testing.assert_allclose(model.df(psi), (model.f(psi + h) - model.f(psi - h)) / (2 * h), rtol=1e-5, atol=1e-9)
        assert np.all(model.df(psi) > 0) and np.all(model.energy(psi) >= 0)


@pytest.mark.parametrize("kappa", [0.0, -1.0, math.nan, math.inf])
def test_bad_kappa_is_refused(kappa: float) -> None:
    stencil, surfaces, _ = strip(8, 1.0)
    with pytest.raises(ValueError, match="kappa"):
        PoissonBoltzmann(stencil, kappa, surfaces)


def test_bad_model_and_nu_are_refused() -> None:
    stencil, surfaces, _ = strip(8, 1.0)
    with pytest.raises(ValueError, match="unknown PB model 'poisson'"):
        PoissonBoltzmann(stencil, 1.0, surfaces, model="poisson")
    with pytest.raises(ValueError, match="nu"):
        PoissonBoltzmann(stencil, 1.0, surfaces, model="bikerman", nu=1.5)
