"""The discrete advection–diffusion problem of one species on fixed (Eulerian) particles.

    ∂c/∂t + u·∇c = (1/Pe) ∇²c  on the fluid particles,

with fixed-concentration, zero-flux and reactive boundaries (:mod:`solver.transport.boundaries`)
and the pair fluxes of :mod:`solver.transport.pairs`. Everything is written per particle in
flux units (mass per time):

    V_i dc_i/dt = (K c)_i + s_i = R_i(c),

K = K_int + Σ_b K_b, where K_int holds the antisymmetric fluid–fluid pair fluxes (its column
sums vanish, so Σ_i (K_int c)_i = 0 to round-off for any c), and each boundary kind b adds the
affine fluxes (K_b c + s_b)_i of its pairs, whose sum over i is the flux through that kind of
surface, B_b(c) = w_bᵀ c + Σ_i s_b,i with w_b the column sums of K_b. Hence

    d/dt Σ_i V_i c_i = Σ_b B_b(c),

the discrete mass balance that :func:`solver.transport.schemes.step` keeps to round-off.
The matrices are assembled once (the particles do not move); the advective part again only
when the caller sets a new velocity. The linear solvers (and their AMG hierarchies) are built
once per (θ, Δt) and reused every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solver.flow.model import HELMHOLTZ_AMG_OPTIONS, JACOBI_CONDITION_LIMIT
from solver.linalg import LinearSolver
from solver.operators import Stencil
from solver.operators.assembly import pair_matrix
from solver.transport import pairs as flux
from solver.transport.boundaries import FIXED, REACTIVE, ZERO_FLUX, TransportBoundaries

#: Relative residual of a step's solve. The mass balance does not depend on it (the step's
#: conservative update, :func:`solver.transport.schemes.step`); the solution does, by about
#: this much relative to c.
STEP_RTOL = 1e-10
#: Relative residual of a steady solve (one solve; a test measures second-order errors of 1e-5).
STEADY_RTOL = 1e-12
#: Largest dimension in which the step solves factorise their matrix (sparse LU) instead of
#: an AMG hierarchy. ``python benchmarks/discharge.py`` (2D, 1.1e4 fluid particles): the LU's
#: fill 9x the nonzeros, a solve 15 SpMV, against 235 SpMV for an AMG-BiCGSTAB solve from
#: zero; ``--dim 3 --size 24`` (9.6e3): fill 44x, a solve 78 SpMV against 122.
DIRECT_MAX_DIM = 2
#: A kept hierarchy or factorisation is rebuilt once a step needs this many times (plus one)
#: the iterations of the first solve after the build: a factorisation costs about 560 SpMV
#: (2D, 1.1e4 particles; ``benchmarks/discharge.py``), a GMRES iteration preconditioned by
#: it about 16.
STEP_REFRESH_RATIO = 4.0
#: η/h in the diffusive weight's r² + η² (as :class:`solver.operators.StandardOperators`).
ETA = 1e-3


@dataclass(frozen=True)
class BoundaryFluxes:
    """Total fluxes through the boundaries, or their time integrals over a step.

    Attributes
    ----------
    inflow
        Into the fluid through fixed-concentration boundaries (negative: outflow).
    consumption
        Out of the fluid through reactive surfaces (≥ 0 for c ≥ 0).
    """

    inflow: float
    consumption: float

    @property
    def net(self) -> float:
        """inflow - consumption: the rate of change of the total mass."""
        return self.inflow - self.consumption


class TransportModel:
    """Matrices, boundary fluxes and linear solvers of one transport problem.

    Parameters
    ----------
    stencil
        The stencil of every particle, fluid and boundary.
    boundaries
        Which particles are fluid, and the kind and surface of the others.
    peclet
        Pe: the diffusivity is 1/Pe.
    velocity
        (n_fluid, dim) the given velocity on the fluid particles, or None (no flow).
    rtol
        Relative residual of the step solves.
    previous
        The model of the same particles before some fluid particles turned solid (a deposit
        grown, say): its step solvers are taken over, their hierarchies or factorisations kept
        as preconditioners of the new matrices (:meth:`solver.linalg.LinearSolver.keep_unknowns`)
        until the convergence-rate check rebuilds them. Ignored when a particle turned fluid.
    """

    def __init__(
        self,
        stencil: Stencil,
        boundaries: TransportBoundaries,
        peclet: float,
        velocity: np.ndarray | None = None,
        rtol: float = STEP_RTOL,
        previous: TransportModel | None = None,
    ) -> None:
        if not (np.isfinite(peclet) and peclet > 0):
            raise ValueError(f"Pe must be a finite number > 0, got {peclet!r}")
        if boundaries.fluid.shape != (stencil.n_particles,):
            raise ValueError("transport: the boundaries need one entry per stencil particle")
        self.stencil, self.boundaries, self.peclet, self.rtol = stencil, boundaries, float(peclet), float(rtol)
        fluid = boundaries.fluid
        self.n_fluid = int(fluid.sum())
        self._number = np.full(fluid.shape[0], -1, dtype=np.int64)
        self._number[fluid] = np.arange(self.n_fluid)
        self.volume = stencil.volume[fluid].copy()
        self._split_pairs()
        self._solvers: dict[tuple[float, float], LinearSolver] = {}
        self._assemble_diffusion()
        self.set_velocity(velocity)
        if previous is not None:
            self._take_solvers(previous)

    def _take_solvers(self, previous: TransportModel) -> None:
        """Adopt ``previous``'s step solvers when every fluid particle here was fluid there."""
        fluid, before = self.boundaries.fluid, previous.boundaries.fluid
        if previous.stencil is not self.stencil or before.shape != fluid.shape or np.any(fluid & ~before):
            return
        kept = previous._number[fluid]
        for (theta, dt), solver in previous._solvers.items():
            if solver.method != self._step_method():
                continue
            solver.keep_unknowns(kept)
            solver.set_matrix(self._step_matrix(theta, dt))
            self._solvers[(theta, dt)] = solver
        previous._solvers = {}

    # --- assembly --------------------------------------------------------------------------

    def _split_pairs(self) -> None:
        """Unique fluid–fluid pairs (i < j) and the (fluid, boundary) pairs of each kind."""
        neighbours, fluid, b = self.stencil.neighbours, self.boundaries.fluid, self.boundaries
        rows, columns = neighbours.row_of_pairs(), neighbours.indices
        index = np.arange(rows.shape[0])
        inner = fluid[rows] & fluid[columns] & (rows < columns)
        self._inner = index[inner]
        outer = fluid[rows] & ~fluid[columns]
        self._outer = {
            kind: flux.boundary_pairs(b, rows[mask], columns[mask], index[mask], neighbours.dx[mask])
            for kind in (FIXED, ZERO_FLUX, REACTIVE)
            for mask in [outer & (b.kind[columns] == kind)]
        }

    def _conductance(self, pair: np.ndarray, partner: np.ndarray | None = None) -> np.ndarray:
        """g_ij of the stencil pairs ``pair``, normalised by ½(s_i + s_partner) (partner: j by default, symmetric)."""
        neighbours, volume = self.stencil.neighbours, self.stencil.volume
        rows, columns = neighbours.row_of_pairs()[pair], neighbours.indices[pair]
        eta2 = (ETA * self.stencil.h) ** 2
        g = flux.diffusive_conductance(volume[rows], volume[columns], neighbours.dx[pair], neighbours.r[pair], self.stencil.grad_w[pair], self.peclet, eta2)
        partner = columns if partner is None else partner
        return g * 0.5 * (self._normalisation[rows] + self._normalisation[partner])

    def _mirror(self, pairs: flux.BoundaryPairs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i, k, pair positions) of the boundary pairs whose ghost copies a fluid particle k ≠ i."""
        if pairs.mirror is None:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, empty
        i, k = self._number[pairs.rows], self._number[pairs.mirror]
        keep = np.flatnonzero((pairs.mirror >= 0) & (i != k))
        return i[keep], k[keep], keep

    def _assemble_diffusion(self) -> None:
        n, neighbours = self.n_fluid, self.stencil.neighbours
        rows_all = neighbours.row_of_pairs()
        self._gradient_normalisation = flux.gradient_normalisation(rows_all, neighbours.n_particles, self.stencil.volume[neighbours.indices], neighbours.dx, self.stencil.grad_w)
        self._normalisation = flux.laplacian_normalisation(
            rows_all, neighbours.n_particles, self.stencil.volume[neighbours.indices], neighbours.dx, neighbours.r, self.stencil.grad_w, (ETA * self.stencil.h) ** 2
        )
        I, J = self._number[rows_all[self._inner]], self._number[neighbours.indices[self._inner]]
        g = self._conductance(self._inner)
        off_rows, off_columns, off_values = [I, J], [J, I], [g, g]
        diagonal = -np.bincount(I, g, minlength=n) - np.bincount(J, g, minlength=n)
        # zero-flux walls: the ghost copies its mirror k, the flux is exchanged i <-> k, half each way
        walls = self._outer[ZERO_FLUX]
        i, k, keep = self._mirror(walls)
        w = 0.5 * self._conductance(walls.pair[keep], None if walls.mirror is None else walls.mirror[keep])
        off_rows += [i, k]
        off_columns += [k, i]
        off_values += [w, w]
        diagonal -= np.bincount(i, w, minlength=n) + np.bincount(k, w, minlength=n)
        self._diffusion = (np.concatenate(off_rows), np.concatenate(off_columns), np.concatenate(off_values), diagonal)
        # boundary pair fluxes, (rows, columns, values) of K_b and the source s_b per kind
        fixed = self._outer[FIXED]
        gamma, sigma = flux.fixed_diffusion(self._conductance(fixed.pair, fixed.rows), fixed, self.boundaries.value_at(fixed.columns, fixed.surface))
        i = self._number[fixed.rows]
        self._diffusion_boundary = {FIXED: ([i], [i], [gamma], np.bincount(i, sigma, minlength=n))}
        reactive = self._outer[REACTIVE]
        if reactive.rows.size and reactive.mirror is None:
            raise ValueError("transport boundaries: reactive walls need mirror particles (their ghost is the mirror value, see solver.transport.pairs)")
        if reactive.rows.size:
            # a pair without a mirror (a corner of a staircase) takes i's own value as the mirror's
            partner = np.where(reactive.mirror >= 0, reactive.mirror, reactive.rows)
            i, k = self._number[reactive.rows], self._number[partner]
            g = self._conductance(reactive.pair, partner)
            mu = flux.reactive_ghost_factor(reactive, self.peclet, self.boundaries.damkohler_of(reactive.columns))
            self._diffusion_boundary[REACTIVE] = ([i, i], [i, k], [-g, g * mu], np.zeros(n))
        else:
            self._diffusion_boundary[REACTIVE] = ([], [], [], np.zeros(n))

    def set_velocity(self, velocity: np.ndarray | None) -> None:
        """Use ``velocity`` (n_fluid, dim) from now on (None: no flow); the advective part is reassembled."""
        n, dim = self.n_fluid, self.stencil.dim
        if velocity is not None:
            velocity = np.asarray(velocity, dtype=np.float64)
            if velocity.shape != (n, dim) or not np.all(np.isfinite(velocity)):
                raise ValueError(f"velocity must be finite with shape ({n}, {dim}), got {velocity.shape}")
            if not np.any(velocity):
                velocity = None
        self.velocity = velocity
        boundary = {kind: (list(r), list(c), list(v), s.copy()) for kind, (r, c, v, s) in self._diffusion_boundary.items()}
        rows, columns, values, diagonal = self._diffusion
        rows, columns, values = [rows], [columns], [values]
        if velocity is not None:
            advective = self._assemble_advection(velocity, boundary[FIXED])
            rows.append(advective[0])
            columns.append(advective[1])
            values.append(advective[2])
            diagonal = diagonal + advective[3]
        # w_b (column sums of K_b) gives the flux through kind b as w_bᵀc + Σ s_b
        self._flux_weights, self._flux_constant = {}, {}
        for kind, (r, c, v, s) in boundary.items():
            r, c, v = (np.concatenate(x) if x else np.zeros(0, dtype=dtype) for x, dtype in ((r, np.int64), (c, np.int64), (v, np.float64)))
            rows.append(r)
            columns.append(c)
            values.append(v)
            self._flux_weights[kind] = np.bincount(c, v, minlength=n)
            self._flux_constant[kind] = float(s.sum())
            if kind == REACTIVE:
                self._reactive_matrix = sp.csr_matrix((v, (r, c)), shape=(n, n))
        self.matrix = pair_matrix(np.concatenate(rows), np.concatenate(columns), np.concatenate(values), diagonal, n)
        self.source = sum(s for (_, _, _, s) in boundary.values())
        self.symmetric = velocity is None and not self._outer[REACTIVE].rows.size
        self._solvers.clear()

    def _assemble_advection(self, velocity: np.ndarray, fixed_entries: tuple):
        """Off-diagonal entries and diagonal of the advective part; the fixed boundaries' part into ``fixed_entries``."""
        n, neighbours, volume, grad_w = self.n_fluid, self.stencil.neighbours, self.stencil.volume, self.stencil.grad_w
        rows_all, columns_all = neighbours.row_of_pairs(), neighbours.indices
        I, J = self._number[rows_all[self._inner]], self._number[columns_all[self._inner]]
        q = flux.advective_coefficient(volume[rows_all[self._inner]], volume[columns_all[self._inner]], velocity[I] + velocity[J], grad_w[self._inner])
        q *= 0.5 * (self._gradient_normalisation[rows_all[self._inner]] + self._gradient_normalisation[columns_all[self._inner]])
        off_rows, off_columns, off_values = [I, J], [J, I], [q, -q]
        diagonal = np.bincount(I, q, minlength=n) - np.bincount(J, q, minlength=n)
        # impermeable walls (zero-flux and reactive): mirror ghost, no-slip velocity, half-exchange i <-> k
        for kind in (ZERO_FLUX, REACTIVE):
            walls = self._outer[kind]
            if walls.mirror is None:
                continue  # without mirrors the impermeable walls' pairs drop out
            i, k, keep = self._mirror(walls)
            pair = walls.pair[keep]
            ghost_velocity = flux.no_slip_ghost(velocity[k], self.boundaries.wall_velocity_of(walls.columns[keep]))
            half = 0.5 * flux.advective_coefficient(volume[walls.rows[keep]], volume[walls.columns[keep]], velocity[i] + ghost_velocity, grad_w[pair])
            half *= 0.5 * (self._gradient_normalisation[walls.rows[keep]] + self._gradient_normalisation[walls.mirror[keep]])
            off_rows += [i, k]
            off_columns += [k, i]
            off_values += [half, -half]
            diagonal += np.bincount(i, half, minlength=n) - np.bincount(k, half, minlength=n)
        fixed = self._outer[FIXED]
        i = self._number[fixed.rows]
        q = flux.advective_coefficient(volume[fixed.rows], volume[fixed.columns], 2.0 * velocity[i], grad_w[fixed.pair])
        q *= self._gradient_normalisation[fixed.rows]
        gamma, sigma = flux.fixed_advection(q, fixed, self.boundaries.value_at(fixed.columns, fixed.surface))
        rows, columns, values, source = fixed_entries
        rows.append(i)
        columns.append(i)
        values.append(gamma)
        source += np.bincount(i, sigma, minlength=n)
        return np.concatenate(off_rows), np.concatenate(off_columns), np.concatenate(off_values), diagonal

    # --- evaluation ------------------------------------------------------------------------

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return self.stencil.dim

    def rate(self, c: np.ndarray) -> np.ndarray:
        """R(c) = K c + s: V_i dc_i/dt of every fluid particle (flux units)."""
        return self.matrix @ c + self.source

    def mass(self, c: np.ndarray) -> float:
        """Σ_i V_i c_i over the fluid particles."""
        return float(np.dot(self.volume, c))

    def consumption(self, c: np.ndarray) -> np.ndarray:
        """(n_fluid,) the rate at which each fluid particle loses the species to its reactive surfaces.

        Its sum is :meth:`boundary_fluxes`'s consumption (the same terms summed by rows).
        """
        return -(self._reactive_matrix @ c)

    def boundary_fluxes(self, c: np.ndarray) -> BoundaryFluxes:
        """B_b(c) = w_bᵀc + Σ s_b: inflow through fixed boundaries, consumption at reactive ones."""
        inflow = float(np.dot(self._flux_weights[FIXED], c)) + self._flux_constant[FIXED]
        consumption = -(float(np.dot(self._flux_weights[REACTIVE], c)) + self._flux_constant[REACTIVE])
        return BoundaryFluxes(inflow, consumption)

    # --- linear solvers --------------------------------------------------------------------

    def _step_matrix(self, theta: float, dt: float) -> sp.csr_matrix:
        return (sp.diags(self.volume / dt) - theta * self.matrix).tocsr()

    def _step_preconditioner(self, theta: float, dt: float) -> str:
        spread = 1.0 + theta * dt * float((abs(self.matrix).sum(axis=1).A1 / self.volume).max())
        if spread <= JACOBI_CONDITION_LIMIT:
            return "jacobi"
        return "lu" if self.dim <= DIRECT_MAX_DIM else "ruge_stuben"

    def _step_method(self) -> str:
        return "cg" if self.symmetric else ("gmres" if self.dim <= DIRECT_MAX_DIM else "bicgstab")

    def step_solver(self, theta: float, dt: float) -> LinearSolver:
        """Solver of (V/Δt - θK) c = b, built on first use for each (θ, Δt) and then reused.

        Gershgorin bounds its spectrum relative to the diagonal V/Δt by 1 + θΔt max_i Σ_j
        |K_ij| / V_i; where that is small, diagonal scaling converges in a few iterations
        (as :meth:`solver.flow.FlowModel.helmholtz_solver`). Beyond it, in 2D a sparse LU
        factorisation, reused by every step with this (θ, Δt) (a solve is then one sweep of
        iterative refinement, one pair of triangular solves); in 3D, where its fill is too large,
        classical AMG.
        """
        key = (float(theta), float(dt))
        solver = self._solvers.get(key)
        if solver is None:
            preconditioner = self._step_preconditioner(theta, dt)
            options = HELMHOLTZ_AMG_OPTIONS if preconditioner == "ruge_stuben" else None
            solver = LinearSolver(self._step_method(), preconditioner, rtol=self.rtol, amg_options=options, refresh_ratio=STEP_REFRESH_RATIO)
            solver.set_matrix(self._step_matrix(theta, dt))
            self._solvers[key] = solver
        return solver

    def steady(self, rtol: float = STEADY_RTOL) -> np.ndarray:
        """The steady state K c + s = 0 (one AMG-preconditioned solve; needs a fixed or reactive boundary)."""
        solver = LinearSolver("cg" if self.symmetric else "gmres", "ruge_stuben", rtol=rtol, amg_options=HELMHOLTZ_AMG_OPTIONS, maxiter=2000)
        solver.set_matrix(-self.matrix)
        solution, info = solver.solve(self.source)
        if not info.converged:
            raise RuntimeError(f"steady transport solve did not converge (relative residual {info.residual:.1e})")
        return solution
