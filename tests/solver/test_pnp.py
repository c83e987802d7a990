"""Poisson–Nernst–Planck (solver.electrostatics.pnp) against Poisson–Boltzmann and a polarisation limit.

References:

- zero current: the Boltzmann distribution n± = e^{∓ψ} makes every Scharfetter–Gummel flux
  vanish, so the steady PNP state is the discrete PB solution of the same Poisson operator,
  and both approach Gouy–Chapman, ψ = 4 artanh(tanh(ζ/4) e^{-κx}), at second order;
- concentration polarisation (Levich 1962; Probstein, *Physicochemical Hydrodynamics*, §6.3):
  a binary electrolyte between a reservoir (n± = 1, ψ = 0, x = 0) and an electrode (x = 1,
  ψ = -V) that holds the cation at n₊ = 1 and blocks the anion. In the thin-double-layer limit
  the bulk is neutral, n₊ = n₋ = c = 1 - Jx/2 (the anion in equilibrium, the cation carried
  by diffusion and migration alike), and the electrode's double layer is in equilibrium,
  1 = c(1)² e^{V}: J = 2(1 - e^{-V/2}), which tends to the limiting current 2 (= 2 D c₀ / L)
  as V grows. The finite Debye length adds a correction of first order in 1/κ.
- conservation: Σ V n changes only by the boundary fluxes (antisymmetric pair fluxes).
"""

import math

import numpy as np
import pytest

from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.electrostatics import ChargedSurfaces, PoissonBoltzmann, gouy_chapman
from solver.electrostatics.pnp import IonState, PoissonNernstPlanck
from solver.kernels import KERNELS
from solver.operators import Stencil

ACROSS = 5


def _strip(nx: int, wall_potential: float, far_potential: float):
    """Lattice of 0 < x < 1, periodic along y: charged walls below x = 0 (ζ = wall_potential) and above x = 1."""
    lattice = walled_lattice((nx, ACROSS), 1.0 / nx, (True, False), wall_layers(2.0))
    x = lattice.points[:, 0]
    charged = ~lattice.fluid
    surfaces = ChargedSurfaces(lattice.fluid, lattice.wall_distance, np.where(x < 0, wall_potential, far_potential), charged, lattice.mirror)
    stencil = Stencil.build(lattice.points, np.full(x.size, nx**-2.0), lattice.box, 1.0 / nx, KERNELS["wendland_c2"])
    return lattice, surfaces, stencil


def _double_layer(nx: int, zeta: float, kappa: float = 20.0):
    """Charged, ion-blocking wall at x = 0; a reservoir (ψ = 0, n± = 1) at x = 1."""
    lattice, surfaces, stencil = _strip(nx, zeta, 0.0)
    reservoir = ~lattice.fluid & (lattice.points[:, 0] > 1.0)
    fixed = np.stack([reservoir, reservoir], axis=1)
    return lattice, surfaces, stencil, PoissonNernstPlanck(stencil, kappa, surfaces, fixed, np.ones(fixed.shape))


@pytest.mark.parametrize("zeta", [1.0, 4.0])
def test_zero_current_state_is_poisson_boltzmann(zeta: float) -> None:
    errors = []
    for nx in (100, 200, 400):
        lattice, surfaces, stencil, pnp = _double_layer(nx, zeta)
        state, info = pnp.solve()
        assert info.converged
        psi, pb_info = PoissonBoltzmann(stencil, 20.0, surfaces).solve()
        assert pb_info.converged
        np.testing.assert_allclose(state.psi, psi, rtol=0, atol=1e-8 * zeta)
        np.testing.assert_allclose(state.cation, np.exp(-state.psi), rtol=1e-10)
        np.testing.assert_allclose(state.anion, np.exp(state.psi), rtol=1e-10)
        x = lattice.points[lattice.fluid, 0]
        outside_first_spacings = 20.0 * x >= 0.3
        errors.append(float(np.abs(state.psi - gouy_chapman(x, zeta, 20.0))[outside_first_spacings].max()) / zeta)
    order = -np.polyfit(np.log([100, 200, 400]), np.log(errors), 1)[0]
    assert errors[-1] < 1e-3 and order > 1.8, (errors, order)


def test_newton_from_uniform_ions_finds_the_same_state() -> None:
    """From ψ = 0, n± = 1 (no guess of the layer) Newton reaches the Boltzmann state of ζ = 4."""
    lattice, surfaces, stencil, pnp = _double_layer(200, 4.0)
    n = pnp.n
    state, info = pnp.solve(IonState(np.zeros(n), np.ones(n), np.ones(n)))
    assert info.converged and info.iterations > 2
    reference, _ = pnp.solve()
    np.testing.assert_allclose(state.psi, reference.psi, rtol=0, atol=1e-8)


def test_ions_are_conserved_to_round_off() -> None:
    """Backward-Euler steps from uniform ions: a closed cell keeps both amounts; with a reservoir and an uptake the change is inflow - uptake."""
    nx = 100
    lattice, surfaces, stencil = _strip(nx, 3.0, -1.0)
    n_all = lattice.points.shape[0]
    for reservoir_on in (False, True):
        top = ~lattice.fluid & (lattice.points[:, 0] > 1.0)
        fixed = np.stack([top, top], axis=1) if reservoir_on else np.zeros((n_all, 2), dtype=bool)
        pnp = PoissonNernstPlanck(stencil, 20.0, surfaces, fixed, np.ones((n_all, 2)), rtol=1e-12)
        if reservoir_on:
            pnp.set_uptake(np.column_stack([np.linspace(0.0, 50.0, pnp.n), np.zeros(pnp.n)]))
        state = IonState(np.zeros(pnp.n), np.ones(pnp.n), np.ones(pnp.n))
        initial = [pnp.amount(state, species) for species in (0, 1)]
        for _ in range(4):
            new, info = pnp.step(state, 1e-3)
            assert info.converged
            for species in (0, 1):
                change = pnp.amount(new, species) - pnp.amount(state, species)
                inflow = 1e-3 * (pnp.boundary_flux(new, species).sum() - pnp.uptake_rate(new, species))
                assert abs(change - inflow) <= 1e-12 * initial[species]
                if not reservoir_on:
                    assert inflow == 0.0
            assert np.abs(new.cation - state.cation).max() > 1e-4  # the ions did move
            state = new


def _polarisation_current(kappa: float, voltage: float) -> tuple[float, float]:
    """(J from the reservoir, J into the electrode) per unit area, κ dx = 1/4."""
    nx = int(4 * kappa)
    lattice, surfaces, stencil = _strip(nx, 0.0, -voltage)
    x = lattice.points[:, 0]
    reservoir, electrode = ~lattice.fluid & (x < 0), ~lattice.fluid & (x > 1)
    fixed = np.stack([reservoir | electrode, reservoir], axis=1)
    pnp = PoissonNernstPlanck(stencil, kappa, surfaces, fixed, np.ones(fixed.shape), rtol=1e-13)
    bulk = 1.0 - (1.0 - math.exp(-voltage / 2.0)) * x[lattice.fluid]  # the neutral bulk as the guess
    state, info = pnp.solve(IonState(np.log(bulk), bulk, bulk))
    assert info.converged
    inflow = pnp.boundary_flux(state, 0)
    near_reservoir = x[lattice.fluid] < 0.5
    width = ACROSS / nx
    return float(inflow[near_reservoir].sum()) / width, -float(inflow[~near_reservoir].sum()) / width


@pytest.mark.parametrize("voltage", [1.0, 2.0, 4.0])
def test_concentration_polarisation_current(voltage: float) -> None:
    analytic = 2.0 * (1.0 - math.exp(-voltage / 2.0))
    currents = []
    for kappa in (100.0, 200.0):
        into, out = _polarisation_current(kappa, voltage)
        assert abs(into - out) <= 1e-9 * into  # steady: what enters leaves at the electrode
        currents.append(into)
    errors = [abs(j / analytic - 1.0) for j in currents]
    order = math.log2(errors[0] / errors[1])  # in the Debye length 1/κ
    extrapolated = 2.0 * currents[1] - currents[0]
    assert errors[1] < 0.02 and 0.8 < order < 1.2, (currents, analytic)
    assert abs(extrapolated / analytic - 1.0) < 5e-4, (extrapolated, analytic)


def test_far_beyond_the_limiting_current_the_solve_still_converges() -> None:
    """V = 40 kT/e from the neutral bulk: Newton stalls, the pseudo-time continuation reaches the steady state.

    Beyond the limiting current the double layer's space charge extends into the bulk and
    the current keeps rising above 2 (over-limiting conduction; Rubinstein & Shtilman 1979).
    """
    into, out = _polarisation_current(50.0, 40.0)
    assert abs(into - out) <= 1e-6 * into
    assert into > 2.0
