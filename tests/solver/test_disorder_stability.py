"""Stability of the implicit schemes on disordered fixed particles (Taylor–Green, 0.3 dx noise).

Reference: a linear one-step map u^{n+1} = M u^n is stable at a step Δt when its spectral
radius ρ(M) ≤ 1 (von Neumann's condition in matrix form, e.g. LeVeque 2007, section 10.5).
Without the convective term every scheme's step is linear in the state: M is measured column
by column with the scheme's own step on a model whose convection is switched off (at Re 0.01
the Taylor–Green convection is 1e-4 of the viscous term).

Measured on nx 12-20, h 0.75 dx, ε = 0.3, Re 0.01: the plain Fatehi–Manzari Laplacian had one
eigenvalue +5150 (nx 20) until a row with a non-negative diagonal fell back; the incremental
projection's step has ρ 1.05-1.4 (standard) and 2-5 (corrected) at 1-1000 times the explicit
viscous step; with the orthogonal projection, the plain Fatehi–Manzari rows still gave P L P an
eigenvalue +1192 on nx 12, seed 0 (ρ 1.025 and 1.057 for implicit1 and implicit2 at 0.1 and
0.3 explicit limits), which the positive entropy rows remove: ρ is 1 (the uniform flow, which
a periodic flow keeps) at every Δt tried here. ``python benchmarks/disorder_spectrum.py``
counts the cases that still grow.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la

from solver.box import Box
from solver.flow import TIME_SCHEMES, FlowModel, FlowState, integrate
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators
from solver.particles import make_particles

REYNOLDS = 0.01
#: explicit viscous limit 0.1 h² Re at h = 0.75 dx, in units of which Δt is given
H_PER_DX = 0.75
#: from a tenth of the explicit limit, where the plain Fatehi–Manzari rows grew, to a thousand
FACTORS = (0.1, 0.3, 1.0, 10.0, 1e3)


def disordered_particles(nx: int, seed: int = 0):
    return make_particles("perturbed", Box.periodic_cube(1.0, 2), nx, noise=0.3, seed=seed)


def disordered_stencil(nx: int, seed: int = 0) -> Stencil:
    box = Box.periodic_cube(1.0, 2)
    particles = disordered_particles(nx, seed)
    return Stencil.build(particles.points, particles.volume, box, H_PER_DX * particles.spacing, KERNELS["wendland_c2"])


def explicit_limit(nx: int) -> float:
    h = H_PER_DX / nx
    return 0.1 * h * h * REYNOLDS


def step_matrix(model: FlowModel, scheme: str, dt: float) -> np.ndarray:
    """M with (u^{n+1}, p^{n+1}) = M (u^n, p^n), from the scheme's step on unit perturbations."""
    n, dim = model.n_fluid, model.dim
    size = n * dim + n
    columns = np.empty((size, size))
    scale = 1.0
    for k in range(size):
        state = np.zeros(size)
        state[k] = scale
        velocity = state[: n * dim].reshape(n, dim)
        new, _ = TIME_SCHEMES[scheme].step(model, FlowState(velocity, state[n * dim :].copy()), dt)
        columns[:, k] = np.concatenate([new.velocity.ravel(), new.pressure]) / scale
    return columns


def model_on(nx: int, family, projection: str, seed: int = 0) -> FlowModel:
    """The Stokes part of the flow model: convection off (``family``: a name or operators built on ``disordered_stencil(nx, seed)``)."""
    model = FlowModel(disordered_stencil(nx, seed), REYNOLDS, family, pressure_rtol=1e-12, projection=projection)
    model.convection = lambda u: np.zeros_like(u)
    return model


def test_corrected_laplacian_has_no_growing_mode_on_disorder():
    """Every eigenvalue of the corrected Laplacian has Re λ ≤ 0 (to rounding) on ε = 0.3, nx 20.

    A row whose diagonal is not negative falls back to B̂_i = I: one particle of 400 here,
    which alone gave an eigenvalue +5150 before (33 fall back in all, the others for an
    ill-conditioned correction system).
    """
    stencil = disordered_stencil(20)
    operators = make_operators(stencil, "corrected")
    eigenvalues = la.eigvals(operators.laplacian_matrix().toarray())
    assert eigenvalues.real.max() <= 1e-10 * np.abs(eigenvalues).max()
    assert operators.n_laplacian_fallback <= 40
    # the fallback is the only change: every other row keeps its negative diagonal
    assert np.all(operators.laplacian_matrix().diagonal() < 0)


def test_auto_projection_is_orthogonal_on_disorder_and_consistent_on_a_lattice():
    assert FlowModel(disordered_stencil(12), REYNOLDS, "corrected").projection == "orthogonal"
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, 12)
    lattice = Stencil.build(particles.points, particles.volume, box, H_PER_DX * particles.spacing, KERNELS["wendland_c2"])
    for family in ("standard", "corrected"):
        assert FlowModel(lattice, REYNOLDS, family).projection == "consistent"


@pytest.mark.parametrize("family", ["standard", "corrected"])
def test_incremental_projection_amplifies_on_disorder(family):
    """The cause: with D ≠ -Gᵀ the incremental projection's step has ρ > 1 (measured ≥ 1.05)."""
    model = model_on(12, family, "consistent")
    radius = np.abs(la.eigvals(step_matrix(model, "implicit1", 10.0 * explicit_limit(12)))).max()
    assert radius > 1.04


@pytest.mark.parametrize("scheme", ["implicit1", "implicit2"])
@pytest.mark.parametrize("family", ["standard", "corrected"])
def test_orthogonal_projection_step_is_stable_at_any_step(family, scheme):
    """ρ(M) ≤ 1 + 1e-6 for Δt from 0.1 to 1000 explicit viscous limits, and the uniform flow is kept (eigenvalue 1)."""
    model = model_on(12, family, "orthogonal")
    for factor in FACTORS:
        matrix = step_matrix(model, scheme, factor * explicit_limit(12))
        radius = np.abs(la.eigvals(matrix)).max()
        assert radius <= 1.0 + 1e-6, (factor, radius)
        uniform = np.zeros(matrix.shape[0])
        uniform[: model.n_fluid * 2] = np.tile([1.0, -0.5], model.n_fluid)
        kept = matrix @ uniform
        assert np.allclose(kept[: model.n_fluid * 2], uniform[: model.n_fluid * 2], atol=1e-8)


def test_unforced_energy_growth_ends_diverged():
    """The incremental projection on disorder grows the energy of a decaying vortex: ``diverged`` ("energy growth")."""
    from ekflow.scenes.taylor_green import exact_solution

    stencil = disordered_stencil(20)
    model = FlowModel(stencil, REYNOLDS, "standard", projection="consistent")
    velocity, pressure = exact_solution(disordered_particles(20).points, 0.0, REYNOLDS)
    _, statistics = integrate(model, "implicit1", FlowState(velocity, pressure), 100 * explicit_limit(20), 20 * 100 * explicit_limit(20))
    assert statistics.status == "diverged"
    assert statistics.reason.startswith("energy growth")
    # the same run with the check off ends "ok": what the status said before
    model.forget_solutions()
    _, unchecked = integrate(model, "implicit1", FlowState(velocity, pressure), 100 * explicit_limit(20), 20 * 100 * explicit_limit(20), energy_check=False)
    assert unchecked.status == "ok"


@pytest.mark.parametrize("scheme", ["implicit1", "implicit2"])
def test_widened_rows_keep_a_start_stable_where_the_plain_rows_grow(scheme):
    """nx 12, seed 9: 17 rows have too few neighbours for a positive exact row on the kernel's
    support; the plain Fatehi–Manzari rows grow there (ρ 1.008 at 0.3 explicit limits,
    ``python benchmarks/disorder_spectrum.py --nx 12 --seeds 9``), the widened entropy rows do not."""
    operators = make_operators(disordered_stencil(12, seed=9), "corrected")
    assert operators.n_laplacian_widened > 0 and operators.n_laplacian_negative == 0
    radii = {}
    for name, built in (("solver", operators), ("plain", make_operators(disordered_stencil(12, seed=9), "corrected", entropy_rows=False))):
        model = model_on(12, built, "orthogonal", seed=9)
        radii[name] = max(np.abs(la.eigvals(step_matrix(model, scheme, factor * explicit_limit(12)))).max() for factor in (0.1, 0.3, 1.0))
    assert radii["solver"] <= 1.0 + 1e-6, radii
    assert radii["plain"] > 1.0 + 1e-4, radii
