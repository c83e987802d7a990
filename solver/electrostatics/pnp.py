"""Poisson–Nernst–Planck for a binary monovalent electrolyte on fixed particles, by Newton.

Units as for Poisson–Boltzmann (:mod:`solver.electrostatics.poisson_boltzmann`): ψ in kT/e,
lengths in L, concentrations n± in units of the bulk salt concentration, time in L²/D (both
ions diffuse with D). With κ the inverse Debye length,

    ∇²ψ = -(κ²/2)(n₊ - n₋),    ∂n±/∂t = -∇·J±,   J± = -(∇n± ± n± ∇ψ).

Discretisation:

- Poisson: the Laplacian, charged-surface (ψ = ζ) and insulating-surface treatment of
  :class:`~solver.electrostatics.PoissonBoltzmann`, assembled by it (so that the two problems
  share one operator);
- Nernst–Planck: Scharfetter–Gummel pair fluxes (:mod:`solver.electrostatics.drift_diffusion`)
  with the species transport's diffusive conductances (:mod:`solver.transport.pairs`: the
  Brookshaw/Morris weight, normalised by its lattice sum), symmetric and positive: Σ_i V_i n_i changes only through the boundaries, and
  the zero-current steady state is the Boltzmann distribution n± = e^{∓ψ} exactly, where the
  Poisson equation becomes PB's ∇²ψ = κ² sinh ψ with the same discrete operator.

A reaction that takes up ions enters as a first-order uptake per particle, k_i n_i
(:meth:`PoissonNernstPlanck.set_uptake`): first order so that a demand beyond what the
electrolyte can supply depletes the ion instead of leaving no positive solution. Boundaries, per boundary particle and
species (``fixed``): a fixed concentration (a reservoir,
or an electrode that holds the ion at a given activity) on a charged surface, whose ζ is the
potential there; every other boundary pair carries no ion flux (a blocking surface). A pair of
electrolyte particle i and fixed boundary particle j carries β_ij G_ij times the
Scharfetter–Gummel flux between (n_i, ψ_i) and the surface values (n_b, ζ), β_ij = 1 + d_j/d_i:
the surface lies d_i from i, and β is the Morris extrapolation that the Laplacian uses.

Solution: Newton on the coupled residual in the unknowns (ψ, ln n₊, ln n₋), so that every
iterate keeps the concentrations positive (in n itself, the linearisation drove the depleted
counter-ion next to a ζ = 4 wall negative, and the steps that avoid it shrank tenfold per
iteration), with the exact Jacobian solved by sparse LU (SuperLU): 3 unknowns a particle,
cheap in 2D to about 10⁵ particles. Steps that would change ψ or ln n by more than
:data:`MAX_STEP` are shortened, then backtracked on the scaled residual norm.

Not modelled: advection of the ions by the flow (a streaming current) and unequal
diffusivities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from solver.electrostatics.boundaries import ChargedSurfaces
from solver.electrostatics.drift_diffusion import pair_flux, pair_flux_derivatives
from solver.electrostatics.poisson_boltzmann import PoissonBoltzmann
from solver.operators import Stencil
from solver.transport.pairs import diffusive_conductance, laplacian_normalisation

#: Valences of the two ions.
VALENCES = (1.0, -1.0)
#: Largest change of ψ (kT/e) and of ln n± in one Newton step: Newton's first steps from a
#: poor guess through a thin double layer at large ζ overshoot by tens of kT/e otherwise.
MAX_STEP = 2.0
#: η of the Brookshaw weights in units of h (as the standard operators, solver.operators).
STANDARD_ETA = 1e-3
#: Pseudo-time continuation of a stalled steady solve (see PoissonNernstPlanck.solve): the
#: growth of Δt per converged step, the Δt (units L²/D) after which the steady equations are
#: solved, and the most Newton iterations it may spend.
PSEUDO_TIME_GROWTH = 4.0
PSEUDO_TIME_END = 1e3
PSEUDO_TIME_ITERATIONS = 400
_ARMIJO = 1e-4
_MAX_HALVINGS = 30


@dataclass(frozen=True)
class IonState:
    """ψ and the two concentrations on the electrolyte particles.

    Attributes
    ----------
    psi, cation, anion
        (n_electrolyte,) each.
    time
        Time in units of L²/D (0 for a steady solve).
    """

    psi: np.ndarray
    cation: np.ndarray
    anion: np.ndarray
    time: float = 0.0

    def concentrations(self) -> tuple[np.ndarray, np.ndarray]:
        """(n₊, n₋)."""
        return self.cation, self.anion


@dataclass(frozen=True)
class PNPInfo:
    """What one Newton solve did: steps, final relative residual, whether it converged, the residual history."""

    iterations: int
    residual: float
    converged: bool
    residuals: tuple[float, ...] = ()


class PoissonNernstPlanck:
    """The coupled problem on the electrolyte particles of one stencil.

    Parameters
    ----------
    stencil
        Every particle, electrolyte and boundary.
    kappa
        κ, the inverse Debye length (units 1/L).
    surfaces
        Electrolyte, charged (ψ = ζ) and insulating particles, as for Poisson–Boltzmann.
    fixed
        (N, 2) bool: boundary particles where the cation (column 0) or the anion (1) is held at
        ``concentration``; they must be charged particles (ψ given there).
    concentration
        (N, 2) the held concentrations (read where ``fixed``).
    operators
        Operator family of the Poisson Laplacian (``corrected`` or ``standard``) or operators
        built on ``stencil``; the ion fluxes always use the standard Laplacian's conductances.
    rtol, max_iterations
        Newton's tolerance on the relative residual and its step limit.
    """

    def __init__(
        self,
        stencil: Stencil,
        kappa: float,
        surfaces: ChargedSurfaces,
        fixed: np.ndarray,
        concentration: np.ndarray,
        operators: str = "corrected",
        rtol: float = 1e-10,
        max_iterations: int = 60,
    ) -> None:
        n_all = stencil.n_particles
        fixed = np.asarray(fixed, dtype=bool)
        concentration = np.asarray(concentration, dtype=np.float64)
        if fixed.shape != (n_all, 2) or concentration.shape != (n_all, 2):
            raise ValueError(f"fixed and concentration must have shape ({n_all}, 2)")
        if np.any(fixed & ~surfaces.charged[:, None]):
            raise ValueError("fixed: an ion can be held only on charged boundary particles (where psi = zeta is given)")
        if np.any(fixed & ~(np.isfinite(concentration) & (concentration >= 0))):
            raise ValueError("concentration: held concentrations must be finite and >= 0")
        self.poisson = PoissonBoltzmann(stencil, kappa, surfaces, operators=operators)
        self.kappa, self.surfaces = float(kappa), surfaces
        self.rtol, self.max_iterations = float(rtol), int(max_iterations)
        electrolyte = surfaces.electrolyte
        self.n = n = int(electrolyte.sum())
        number = np.full(n_all, -1, dtype=np.int64)
        number[electrolyte] = np.arange(n)
        self.volume = stencil.volume[electrolyte]
        neighbours = stencil.neighbours
        rows, columns = neighbours.row_of_pairs(), neighbours.indices
        eta2 = (STANDARD_ETA * stencil.h) ** 2
        volume = stencil.volume
        conductance = diffusive_conductance(volume[rows], volume[columns], neighbours.dx, neighbours.r, stencil.grad_w, 1.0, eta2)
        # the lattice sum of the Brookshaw weights misses its continuous value by a factor
        # fixed by h/dx (solver.transport.pairs): normalised as the species transport is
        scale = laplacian_normalisation(rows, n_all, volume[columns], neighbours.dx, neighbours.r, stencil.grad_w, eta2)
        inner = electrolyte[rows] & electrolyte[columns]
        # G = ½(G_ij + G_ji), G_ij = g_ij ½(s_i + s_j): symmetric to the last bit, which makes
        # the pair fluxes antisymmetric to the last bit
        weighted = sp.csr_matrix(
            (conductance[inner] * 0.5 * (scale[rows[inner]] + scale[columns[inner]]), (number[rows[inner]], number[columns[inner]])),
            shape=(n, n),
        )
        symmetric = (0.5 * (weighted + weighted.T)).tocoo()
        self._i, self._j, self._g = symmetric.row, symmetric.col, symmetric.data
        self.uptake = np.zeros((n, 2))
        self._boundary = []
        for species in range(2):
            pairs = electrolyte[rows] & fixed[columns, species]
            beta = surfaces.extrapolation_factor(rows[pairs], columns[pairs])
            self._boundary.append(
                (
                    number[rows[pairs]],
                    beta * conductance[pairs] * scale[rows[pairs]],
                    concentration[columns[pairs], species],
                    surfaces.zeta[columns[pairs]],
                )
            )

    # --- fluxes ---------------------------------------------------------------------------

    def _species_residual(self, species: int, n_s: np.ndarray, psi: np.ndarray) -> np.ndarray:
        z = VALENCES[species]
        inner = pair_flux(self._g, n_s[self._i], n_s[self._j], z * (psi[self._j] - psi[self._i]))
        rows, conductance, held, zeta = self._boundary[species]
        boundary = pair_flux(conductance, n_s[rows], held, z * (zeta - psi[rows]))
        return np.bincount(self._i, inner, minlength=self.n) + np.bincount(rows, boundary, minlength=self.n)

    def boundary_flux(self, state: IonState, species: int) -> np.ndarray:
        """Rate each electrolyte particle gains ``species`` through its held boundaries, (n,) (units of Σ V n per time)."""
        z = VALENCES[species]
        rows, conductance, held, zeta = self._boundary[species]
        n_s = state.concentrations()[species]
        return np.bincount(rows, pair_flux(conductance, n_s[rows], held, z * (zeta - state.psi[rows])), minlength=self.n)

    def amount(self, state: IonState, species: int) -> float:
        """Σ_i V_i n_i of ``species`` in the electrolyte."""
        return float(self.volume @ state.concentrations()[species])

    def residual(self, state: IonState, previous: IonState | None = None, dt: float = math.inf) -> np.ndarray:
        """(3n,) [Poisson; cation; anion]; with ``previous`` and ``dt`` the backward-Euler balance V (n - nᵒ)/Δt = Σ F."""
        psi = state.psi
        poisson = self.poisson.laplacian @ psi + self.poisson.boundary_part + 0.5 * self.kappa**2 * (state.cation - state.anion)
        parts = [poisson]
        for species, n_s in enumerate(state.concentrations()):
            balance = self._species_residual(species, n_s, psi) - self.uptake[:, species] * n_s
            if previous is not None and math.isfinite(dt):
                balance = balance - self.volume * (n_s - previous.concentrations()[species]) / dt
            parts.append(balance)
        return np.concatenate(parts)

    def jacobian(self, state: IonState, dt: float = math.inf) -> sp.csr_matrix:
        """The exact Jacobian of :meth:`residual` in the unknowns (ψ, n₊, n₋)."""
        n, psi = self.n, state.psi
        blocks = [[self.poisson.laplacian, sp.diags(np.full(n, 0.5 * self.kappa**2)), sp.diags(np.full(n, -0.5 * self.kappa**2))], [None] * 3, [None] * 3]
        i, j = self._i, self._j
        for species, n_s in enumerate(state.concentrations()):
            z = VALENCES[species]
            d_ni, d_nj, d_delta = pair_flux_derivatives(self._g, n_s[i], n_s[j], z * (psi[j] - psi[i]))
            rows, conductance, held, zeta = self._boundary[species]
            b_ni, _, b_delta = pair_flux_derivatives(conductance, n_s[rows], held, z * (zeta - psi[rows]))
            diagonal_n = np.bincount(i, d_ni, minlength=n) + np.bincount(rows, b_ni, minlength=n) - self.uptake[:, species]
            if math.isfinite(dt):
                diagonal_n = diagonal_n - self.volume / dt
            # Δ = z(ψ_j - ψ_i): ∂/∂ψ_j = z ∂F/∂Δ, ∂/∂ψ_i = -z ∂F/∂Δ
            diagonal_psi = -z * (np.bincount(i, d_delta, minlength=n) + np.bincount(rows, b_delta, minlength=n))
            concentration_block = sp.csr_matrix((d_nj, (i, j)), shape=(n, n)) + sp.diags(diagonal_n)
            potential_block = sp.csr_matrix((z * d_delta, (i, j)), shape=(n, n)) + sp.diags(diagonal_psi)
            blocks[1 + species][0] = potential_block
            blocks[1 + species][1 + species] = concentration_block
        return sp.bmat(blocks, format="csc")

    # --- Newton ---------------------------------------------------------------------------

    def _scales(self, state: IonState) -> np.ndarray:
        """The size of the terms that balance in each of the three equations (as PB's s)."""
        n = self.n
        scales = [float(np.linalg.norm(self.poisson.boundary_part)) + float(np.linalg.norm(self.charge_density(state)))]
        for species, n_s in enumerate(state.concentrations()):
            rows, conductance = self._boundary[species][:2]
            outflow = (np.bincount(self._i, self._g, minlength=n) + np.bincount(rows, conductance, minlength=n)) * n_s
            scales.append(float(np.linalg.norm(outflow)))
        return np.where(np.array(scales) > 0, scales, 1.0)

    def _parts(self, residual: np.ndarray, scales: np.ndarray) -> np.ndarray:
        """‖R_ψ‖, ‖R₊‖, ‖R₋‖ over their scales."""
        n = self.n
        return np.array([np.linalg.norm(residual[k * n : (k + 1) * n]) for k in range(3)]) / scales

    def initial_state(self) -> IonState:
        """PB's initial guess for ψ (Gouy–Chapman from the nearest charged surface) with Boltzmann ions."""
        psi = self.poisson.initial_guess()
        return IonState(psi, np.exp(-psi), np.exp(psi))

    def _newton(self, state: IonState, previous: IonState | None, dt: float) -> tuple[IonState, PNPInfo]:
        """Damped Newton: positivity and ψ-step limits, then Armijo backtracking on the scaled residual."""
        n = self.n
        residual = self.residual(state, previous, dt)
        scales = self._scales(state)
        relative = float(self._parts(residual, scales).max())
        history = [relative]
        iterations = 0
        while relative > self.rtol and iterations < self.max_iterations:
            # unknowns (ψ, ln n₊, ln n₋): ∂R/∂ln n = (∂R/∂n) n, and n = n e^{t Δ} stays positive
            log_scaling = sp.diags(np.concatenate([np.ones(n), state.cation, state.anion]))
            step = spla.splu((self.jacobian(state, dt) @ log_scaling).tocsc()).solve(-residual)
            iterations += 1
            d_psi, d_plus, d_minus = step[:n], step[n : 2 * n], step[2 * n :]
            t = min(1.0, MAX_STEP / max(float(np.abs(step).max()), 1e-300))
            norm = float(np.linalg.norm(self._parts(residual, scales)))
            accepted = False
            for _ in range(_MAX_HALVINGS):
                trial = IonState(state.psi + t * d_psi, state.cation * np.exp(t * d_plus), state.anion * np.exp(t * d_minus), state.time)
                trial_residual = self.residual(trial, previous, dt)
                if np.linalg.norm(self._parts(trial_residual, scales)) <= (1.0 - _ARMIJO * t) * norm:
                    accepted = True
                    break
                t *= 0.5
            if not accepted:
                break
            state, residual = trial, trial_residual
            scales = self._scales(state)
            relative = float(self._parts(residual, scales).max())
            history.append(relative)
        return state, PNPInfo(iterations, relative, bool(relative <= self.rtol), tuple(history))

    def solve(self, guess: IonState | None = None) -> tuple[IonState, PNPInfo]:
        """The steady state from ``guess`` (default :meth:`initial_state`); every region must reach a held boundary.

        Newton first; where it stalls (a poor guess through a thin double layer), pseudo-time
        continuation: backward-Euler steps from the guess, Δt starting at the double layer's
        relaxation time 1/κ² and growing :data:`PSEUDO_TIME_GROWTH`-fold after every converged
        step (halved after a failed one), each step a Newton solve from the last, then Newton
        on the steady equations once Δt reaches :data:`PSEUDO_TIME_END`.
        """
        start = guess or self.initial_state()
        state, info = self._newton(start, None, math.inf)
        if info.converged:
            return state, info
        iterations, history = info.iterations, list(info.residuals)
        state, dt = start, 1.0 / self.kappa**2
        while dt < PSEUDO_TIME_END and iterations < PSEUDO_TIME_ITERATIONS:
            trial, step_info = self._newton(state, state, dt)
            iterations += step_info.iterations
            if step_info.converged:
                state, dt = trial, dt * PSEUDO_TIME_GROWTH
            else:
                dt *= 0.5
                if dt < 1e-6 / self.kappa**2:
                    break
        state, info = self._newton(state, None, math.inf)
        history.extend(info.residuals)
        return state, PNPInfo(iterations + info.iterations, info.residual, info.converged, tuple(history))

    def step(self, previous: IonState, dt: float) -> tuple[IonState, PNPInfo]:
        """Advance ``previous`` by ``dt`` (units L²/D) with backward Euler.

        One step where Newton converges; otherwise substeps from the double layer's
        relaxation time 1/κ², growing :data:`PSEUDO_TIME_GROWTH`-fold after each converged one
        (halved after a failure), that land exactly on ``previous.time + dt``.
        """
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        state, info = self._newton(previous, previous, dt)
        if info.converged:
            return IonState(state.psi, state.cation, state.anion, previous.time + dt), info
        iterations, elapsed, sub, state = info.iterations, 0.0, min(dt, 1.0 / self.kappa**2), previous
        while elapsed < dt and iterations < PSEUDO_TIME_ITERATIONS:
            sub = min(sub, dt - elapsed)
            trial, step_info = self._newton(state, state, sub)
            iterations += step_info.iterations
            if step_info.converged:
                state, elapsed, sub = trial, elapsed + sub, sub * PSEUDO_TIME_GROWTH
            elif sub < 1e-6 / self.kappa**2:
                break
            else:
                sub *= 0.5
        converged = elapsed >= dt
        return IonState(state.psi, state.cation, state.anion, previous.time + elapsed), PNPInfo(iterations, step_info.residual if converged else math.inf, converged)

    def reaches_held_boundary(self, species: int) -> np.ndarray:
        """(n,) bool: electrolyte particles connected through the electrolyte to a boundary that holds ``species``.

        A steady state exists only where every region reaches one; elsewhere the amount of
        the ion in the region is set by its history (use :meth:`step`).
        """
        graph = sp.csr_matrix((np.ones(self._i.size), (self._i, self._j)), shape=(self.n, self.n))
        _, region = connected_components(graph, directed=False)
        held = np.zeros(region.max() + 1 if region.size else 0, dtype=bool)
        held[region[self._boundary[species][0]]] = True
        return held[region]

    def set_uptake(self, coefficients: np.ndarray) -> None:
        """k (n_electrolyte, 2) ≥ 0: each particle loses k_i n_i of the cation (column 0) and the anion (1) per unit time."""
        coefficients = np.asarray(coefficients, dtype=np.float64)
        if coefficients.shape != (self.n, 2) or not np.all(np.isfinite(coefficients) & (coefficients >= 0)):
            raise ValueError(f"uptake coefficients must be finite, >= 0, with shape ({self.n}, 2)")
        self.uptake = coefficients

    def uptake_rate(self, state: IonState, species: int) -> float:
        """Σ_i k_i n_i: what the uptake removes per unit time."""
        return float(self.uptake[:, species] @ state.concentrations()[species])

    def charge_density(self, state: IonState) -> np.ndarray:
        """ρ_e = (κ²/2)(n₊ - n₋) on the electrolyte particles (∇²ψ = -ρ_e), as PB's charge density."""
        return 0.5 * self.kappa**2 * (state.cation - state.anion)
