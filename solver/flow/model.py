"""The discrete incompressible Navier–Stokes problem on fixed (Eulerian) particles.

du/dt + (u·∇)u = -∇p + ν ∇²u + f,  ∇·u = 0,  ν = 1/Re, on fluid particles in a box periodic
along some axes and bounded by no-slip walls of fixed particles along the others.

Every operator acting on the fluid unknowns is assembled once from the stencil's pair
weights: the velocity operators with the walls' Morris/Holmes extrapolation folded into their
diagonals and an affine wall part, the pressure operators with a zero normal derivative. The
AMG hierarchies of the pressure Poisson and the Helmholtz matrices are built once per time
step size and reused for every step.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Callable

import numpy as np
import scipy.sparse as sp

from solver.flow.boundaries import Walls
from solver.flow.state import DivergedError
from solver.linalg import LinearSolver
from solver.linalg.block_cg import BlockJacobiCG
from solver.flow._assembly_kernels import assemble_pressure, assemble_velocity, largest_asymmetry, strong_regions, wall_parts
from solver.operators import Operators, Stencil, make_operators
from solver.operators._pair_kernels import assemble_stacked
from solver.operators._stacked_kernels import make_stacked_kernels

if TYPE_CHECKING:  # annotation only: the shared solvers build on this module
    from solver.flow.shared_solvers import SharedSolvers

BodyForce = Callable[[float], np.ndarray]

#: Largest Gershgorin estimate of a Helmholtz matrix's condition number solved with diagonal
#: scaling instead of AMG (about √100·10 = 100 cheap iterations at the very worst).
JACOBI_CONDITION_LIMIT = 100.0

#: Relative residual ‖b - Lφ‖/‖b‖ of the pressure Poisson solve, b = ∇·u*/Δt. The unknown is
#: the increment φ, started from earlier increments (:data:`POISSON_HISTORY`), and the
#: velocity sees it only through Δt ∇φ. Measured: the Taylor–Green error (nx 50, implicit2) is
#: the same to 7 digits for 1e-5, 1e-6 and 1e-9; 1e-6 lets the spurious w of the extruded 3D
#: vortex reach 1e-10 (5e-12 at 1e-7). (Before the history and HELMHOLTZ_RTOL: on the
#: 160 000-particle lattice 1e-7 needed 4 iterations a step where 1e-9 needed 6.)
POISSON_RTOL = 1e-7

#: Relative residual of the Helmholtz (velocity) solves. Their error reaches the Poisson
#: right-hand side b = ∇·u*/Δt through a divergence (about 1/dx) and a division by Δt, while b
#: itself is small (the divergence one step creates): on the 160 000-particle Taylor–Green
#: lattice (dt = h/4), ‖b‖ is about 1e-8 of ‖D‖‖u*‖/Δt. At 1e-9 the Helmholtz error was the
#: part of b that no earlier solution predicts, and the Poisson solve needed 5 iterations a
#: step; at 1e-11, 1 (0-2), for one more Jacobi-CG iteration per component (measured over
#: 40 steps; 1e-13 gives 0-1). The Poisson solve removes that error's divergent part either
#: way, so the solution is the same; only the work moves to the cheap solve. This holds for
#: the diagonally scaled solves (small ν Δt). Where AMG preconditions the Helmholtz solves
#: (large ν Δt) the amplification 1/Δt is small and an iteration costs a multigrid cycle:
#: there :data:`HELMHOLTZ_AMG_RTOL` (on eof_channel, nx 40, 1e-11 took 181 Helmholtz
#: iterations against 140 for the same 10 Poisson iterations).
HELMHOLTZ_RTOL = 1e-11

#: The projections of the implicit schemes (see :class:`FlowModel`).
PROJECTIONS = ("auto", "consistent", "orthogonal")

#: |D + Gᵀ| relative to max |G| below which the divergence counts as the gradient's negative
#: transpose (a lattice: 1e-16; 0.3 dx disorder: order 1).
ADJOINT_TOLERANCE = 1e-10
HELMHOLTZ_AMG_RTOL = 1e-9


def helmholtz_tolerance(rtol: float | None, preconditioner: str) -> float:
    """The Helmholtz tolerance: ``rtol`` when given, else the default for ``preconditioner``."""
    if rtol is not None:
        return rtol
    return HELMHOLTZ_RTOL if preconditioner == "jacobi" else HELMHOLTZ_AMG_RTOL

_GAUSS_SEIDEL = {"presmoother": ("gauss_seidel", {"sweep": "forward"}), "postsmoother": ("gauss_seidel", {"sweep": "backward"})}
#: Classical AMG of the Helmholtz solves where diagonal scaling is not enough.
HELMHOLTZ_AMG_OPTIONS = {**_GAUSS_SEIDEL, "max_coarse": 500}

#: Preconditioners of the pressure Poisson solve: (pyamg solver, options, cycle). Both use one
#: forward Gauss–Seidel sweep before and one backward after the coarse correction (symmetric,
#: as CG needs; pyamg's default symmetric sweeps cost twice as much for ~1 iteration in 8) and
#: a dense coarsest level of up to 500 unknowns (pyamg: 10; fewer levels, whose per-level
#: overhead dominates there). ``classical``: Ruge–Stüben V-cycle. ``aggregation``: smoothed
#: aggregation with an energy-minimising prolongator and a W-cycle (operator complexity 1.04
#: against classical AMG's 1.24 on the perturbed corrected Laplacian; at N = 1e6 11 BiCGSTAB
#: iterations against 14, about half the work, and 9 -> 11 iterations from N = 1e4 to 1e6
#: against 7 -> 14); benchmarks/flow.py measures both.
POISSON_PRECONDITIONERS: dict[str, tuple[str, dict, str]] = {
    "classical": ("ruge_stuben", {**_GAUSS_SEIDEL, "max_coarse": 500}, "V"),
    "aggregation": ("smoothed_aggregation", {**_GAUSS_SEIDEL, "smooth": "energy", "improve_candidates": None, "max_coarse": 500}, "W"),
}

#: Largest operator complexity of a classical hierarchy kept for a symmetric Laplacian. On a
#: stencil of nine entries a row (h = 0.75 dx on the lattice, where the diagonal neighbours
#: carry 0.5 % of the weight: a five-point Laplacian) classical coarsening is red-black: half
#: the unknowns with 21 entries a row, operator complexity 2.55. Its V-cycle then costs
#: 15 SpMV against aggregation's 9; measured over 30 Taylor–Green steps on the 160 000-particle
#: lattice (with the history below), 94 SpMV of Poisson work a step against 66.
MAX_CLASSICAL_COMPLEXITY = 2.0


#: Earlier pressure increments whose best combination starts the next Poisson solve (Fischer's
#: projection, :mod:`solver.linalg.history`). Measured over 40-150 steps of Taylor–Green
#: (Re 100, dt = h/4), iterations per step with the previous increment as the guess, then
#: with 2, 4 and 6 kept: lattice nx 200: 5.0, 1.7, 1.4, 1.3; perturbed (0.2 dx, BiCGSTAB)
#: nx 100: 4.2, -, 2.5, 2.8; Re 0.01 with dt 100 times larger (implicit1): 5.5, -, 2.9, 2.7.
#: (Measured with the Helmholtz tolerance at 1e-9; on the 160 000-particle lattice the
#: Helmholtz error then made b change unpredictably, 4.4 -> 3.7, until HELMHOLTZ_RTOL.)
POISSON_HISTORY = 4


def poisson_solver(method: str, rtol: float, history: int = POISSON_HISTORY, preconditioner: str | None = None) -> LinearSolver:
    """The pressure Poisson solver (singular: constant null space).

    ``method`` is cg (symmetric Laplacian) or bicgstab; ``preconditioner`` a name in
    :data:`POISSON_PRECONDITIONERS`, by default classical for cg and aggregation otherwise.
    """
    name = preconditioner or ("classical" if method == "cg" else "aggregation")
    amg, options, cycle = POISSON_PRECONDITIONERS[name]
    return LinearSolver(method, amg, singular=True, rtol=rtol, amg_options=options, cycle=cycle, history=history)


def pressure_poisson_solver(
    laplacian: sp.csr_matrix, symmetric: bool, rtol: float, history: int = POISSON_HISTORY, components: np.ndarray | None = None
) -> LinearSolver:
    """The Poisson solver for ``laplacian``, its hierarchy built (see :data:`MAX_CLASSICAL_COMPLEXITY`).

    ``components``: the connected fluid region of each unknown, each with its own pressure
    constant (:func:`fluid_regions`); None: one region.
    """
    solver = poisson_solver("cg" if symmetric else "bicgstab", rtol, history)
    solver.set_matrix(laplacian, components=components)
    solver.prepare()
    if symmetric and solver.operator_complexity > MAX_CLASSICAL_COMPLEXITY:
        solver = poisson_solver("cg", rtol, history, preconditioner="aggregation")
        solver.set_matrix(laplacian, components=components)
        solver.prepare()
    return solver


#: A stencil pair whose Laplacian weight is below this fraction of its row's diagonal does not
#: join two fluid regions. A pocket of a 3D image that touches the rest only at a voxel corner
#: hangs on such pairs: with one pressure constant for both, the pressure solve of the first
#: step stalled at a relative residual of 3e-2 (895 788 particles, two 16-particle pockets whose
#: links weigh under 1e-2 of the diagonal); a random consistent right-hand side took 7 iterations.
WEAK_LINK = 1e-2


def fluid_regions(laplacian: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Number of fluid regions that no stencil pair joins, and the region of each unknown.

    A pore that the image's walls enclose apart from the rest has a pressure constant of its
    own: one null vector of the pressure Laplacian per region. Pairs weaker than
    :data:`WEAK_LINK` of their row's diagonal are left out: the region they would join is
    nearly disconnected, and its near-null mode is treated as a null one.
    """
    count, region = strong_regions(laplacian.indptr, laplacian.indices, laplacian.data, WEAK_LINK)
    return int(count), region


_STACKED_KERNELS: dict[int, object] = {}


def stacked_kernels(dim: int):
    """The compiled stacked products for ``dim``, built once per process."""
    if dim not in _STACKED_KERNELS:
        _STACKED_KERNELS[dim] = make_stacked_kernels(dim)
    return _STACKED_KERNELS[dim]


def _field(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


class StackedOperators:
    """A Laplacian and the dim gradient matrices of one field on one CSR pattern.

    The gradient exists only in this layout (the compiled products); the Laplacian is also
    handed to the linear solvers as a scipy matrix sharing its arrays.
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, laplacian: np.ndarray, gradient: np.ndarray) -> None:
        n = indptr.shape[0] - 1
        indptr, indices = np.asarray(indptr, dtype=np.int32), np.asarray(indices, dtype=np.int32)
        # unsigned indices (see solver.operators._stacked_kernels), as views: the same bits
        self.indptr, self.indices = indptr.view(np.uint32), indices.view(np.uint32)
        self._signed = (indptr, indices, n)
        self.laplacian = np.ascontiguousarray(laplacian, dtype=np.float64)
        self.gradient = np.ascontiguousarray(gradient, dtype=np.float64)

    def laplacian_matrix(self) -> sp.csr_matrix:
        """The Laplacian as a scipy CSR matrix (sharing this object's arrays)."""
        indptr, indices, n = self._signed
        return sp.csr_matrix((self.laplacian, indices, indptr), shape=(n, n))


class FlowModel:
    """Operators, matrices and linear solvers of one Eulerian flow problem.

    Parameters
    ----------
    stencil
        The stencil of all particles, fluid and wall.
    reynolds
        Re; the kinematic viscosity is 1/Re.
    operators
        Operator family, ``standard`` or ``corrected``, or operators already built on
        ``stencil`` (a scene that also solves Poisson–Boltzmann on it builds them once).
    body_force
        f(t) returning (n_fluid, dim), or None.
    walls
        The wall particles and their velocities; None when every particle is fluid.
    rtol
        Relative tolerance of the Helmholtz (velocity) solves; None: :data:`HELMHOLTZ_RTOL`
        with diagonal scaling, :data:`HELMHOLTZ_AMG_RTOL` with AMG.
    pressure_rtol
        Relative tolerance of the pressure Poisson solve (see :data:`POISSON_RTOL`).
    projection
        ``consistent``: the implicit schemes' incremental projection with the pressure
        Laplacian and the consistent gradient; ``orthogonal``: the projection onto the
        null space of the divergence D orthogonal in Σ_i |u_i|², with -Dᵀ as its gradient
        (:meth:`project`, non-incremental; :mod:`solver.flow.schemes`); ``auto``
        (default): orthogonal where there are no walls and the gradient is not the negative
        transpose of the divergence (disordered particles), consistent otherwise. On a
        lattice both are the same operators, so ``auto`` changes nothing there.
    solvers
        Linear solvers shared with the models of other configurations of the same particles
        (:class:`solver.flow.shared_solvers.SharedSolvers`, moving particles); None: this
        model builds its own on first use, and ``rtol`` and ``pressure_rtol`` apply to them.
    """

    #: ``consistent`` or ``orthogonal`` (see the ``projection`` parameter)
    projection: str
    #: whether the mean of the viscous term is removed (periodic disordered particles, see __init__)
    mean_free_viscous: bool

    def __init__(
        self,
        stencil: Stencil,
        reynolds: float,
        operators: str | Operators = "corrected",
        body_force: BodyForce | None = None,
        walls: Walls | None = None,
        rtol: float | None = None,
        pressure_rtol: float = POISSON_RTOL,
        projection: str = "auto",
        solvers: SharedSolvers | None = None,
    ) -> None:
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if not (np.isfinite(reynolds) and reynolds > 0):
            raise ValueError(f"Re must be a finite number > 0, got {reynolds!r}")
        self.viscosity = 1.0 / float(reynolds)
        self.walls = walls
        self.body_force = body_force
        # the stencil and the pair weights are not kept: after assembly they would be two
        # thirds of a 3D run's memory (see docs/performance.md, "Memory")
        self.h, self._dim, self.mean_neighbours = stencil.h, stencil.dim, stencil.mean_neighbours
        used_rows = None if walls is None else walls.fluid
        self._assemble(stencil, make_operators(stencil, operators, used_rows) if isinstance(operators, str) else operators)
        self._shared = solvers
        self._pressure_rtol = pressure_rtol
        self._pressure_solver: LinearSolver | None = None
        self._helmholtz: dict[float, LinearSolver | BlockJacobiCG] = {}
        self._rtol = rtol
        if projection == "auto":
            projection = "orthogonal" if walls is None and not self._adjoint() else "consistent"
        self.projection = projection
        # the mean of ν∇²u over a periodic box is zero; the corrected Laplacian's columns do
        # not sum to zero on disorder, so without this its Helmholtz solve changes Σu (the
        # Taylor–Green run on 0.3 dx disorder ended at a uniform flow of 1.4e-2, against the
        # start's mean 1.7e-3). The orthogonal projection keeps Σu (D_a 1 = 0).
        self.mean_free_viscous = projection == "orthogonal"
        self._projection_solver: LinearSolver | None = None
        self._divergence_matrix: sp.csr_matrix | None = None

    def _adjoint(self) -> bool:
        """Whether D = -Gᵀ to rounding, the divergence the negative transpose of the gradient."""
        gradient = self._pressure
        indptr, indices, n = gradient._signed
        velocity = self._velocity
        for axis in range(self.dim):
            g = sp.csr_matrix((gradient.gradient[:, axis], indices, indptr), shape=(n, n))
            d = sp.csr_matrix((velocity.gradient[:, axis], velocity._signed[1], velocity._signed[0]), shape=(n, n))
            scale = float(abs(g.data).max()) if g.nnz else 0.0
            if scale > 0 and abs(d + g.T).max() > ADJOINT_TOLERANCE * scale:
                return False
        return True

    @property
    def divergence_matrix(self) -> sp.csr_matrix:
        """D, (n_fluid, dim·n_fluid), on the velocity components stacked axis by axis (without the walls' affine part)."""
        if self._divergence_matrix is None:
            velocity = self._velocity
            indptr, indices, n = velocity._signed
            self._divergence_matrix = sp.hstack(
                [sp.csr_matrix((velocity.gradient[:, axis], indices, indptr), shape=(n, n)) for axis in range(self.dim)], format="csr"
            )
        return self._divergence_matrix

    def project(self, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        """The orthogonal projection of ``u`` onto ∇·u = 0: u + Δt Dᵀφ with D Dᵀ φ = -∇·u / Δt.

        ∇·u is :meth:`divergence` (D u plus the walls' affine part). The projection is
        orthogonal in Σ_i |u_i|² (equal particle volumes), so it never adds kinetic energy,
        whatever the discrete divergence; its potential φ is the pressure of a
        non-incremental step with -Dᵀ as gradient. D Dᵀ is symmetric positive semi-definite,
        and the right-hand side lies in its range (that of D), so CG converges.

        Returns
        -------
        velocity, potential, iterations
        """
        matrix = self.divergence_matrix
        if self._projection_solver is None:
            # the solver's convention: a matrix with a negative diagonal, solved as -A x = -b
            options = {**_GAUSS_SEIDEL, "max_coarse": 500, "coarse_solver": ("pinv", {"rtol": 1e-10})}
            self._projection_solver = LinearSolver("cg", "smoothed_aggregation", rtol=self._pressure_rtol, amg_options=options, cycle="W")
            self._projection_solver.set_matrix(-(matrix @ matrix.T).tocsr())
        rhs = self.divergence(u) / dt
        potential, info = self._projection_solver.solve(rhs, x0=np.zeros(self.n_fluid))
        if not info.converged:
            raise DivergedError(-1, f"projection solve did not converge (relative residual {info.residual:.1e})")
        correction = (matrix.T @ potential).reshape(self.dim, self.n_fluid).T
        return u + dt * correction, potential, info.iterations

    @staticmethod
    def _symmetric(matrix: sp.csr_matrix) -> bool:
        # the corrected Laplacian is symmetric too where every neighbourhood is the same (the
        # lattice); CG then needs half the work of BiCGSTAB per iteration
        # compiled: scipy's matrix - matrix.T held three copies of the matrix
        if not matrix.has_sorted_indices:
            matrix.sort_indices()
        return bool(largest_asymmetry(matrix.indptr, matrix.indices, matrix.data) <= 1e-12 * abs(matrix.data).max())

    def _assemble(self, stencil: Stencil, operators: Operators) -> None:
        if operators.stencil.n_particles != stencil.n_particles:
            raise ValueError(f"operators are for {operators.stencil.n_particles} particles, the stencil has {stencil.n_particles}")
        # the operators' own pairs: the corrected Laplacian may widen some rows' support
        walls, neighbours = self.walls, operators.stencil.neighbours
        n_all, dim = stencil.n_particles, stencil.dim
        self._kernels = stacked_kernels(dim)
        if walls is None:
            # every particle fluid: the pressure and velocity operators are the same, on one
            # CSR pattern straight from the neighbour list (no wall folding, no mirrors)
            self._pressure = self._velocity = StackedOperators(
                *assemble_stacked(neighbours.indptr, neighbours.indices, operators.laplacian_weights, operators.gradient_weights)
            )
            self.pressure_laplacian = self.velocity_laplacian = self._pressure.laplacian_matrix()
            self.pressure_laplacian.has_sorted_indices = True
            self.fluid, self.n_fluid = np.ones(n_all, dtype=bool), n_all
            self.laplacian_wall_part = np.zeros((n_all, dim))
            self.gradient_wall_part = [np.zeros((n_all, dim)) for _ in range(dim)]
            self._gradient_wall, self._divergence_wall, self._laplacian_wall = np.zeros((0, 0, 0)), None, None
            return
        fluid = walls.fluid
        self.fluid = fluid
        fluid_rows = np.flatnonzero(fluid)
        number = np.full(n_all, -1, dtype=np.int64)
        number[fluid_rows] = np.arange(fluid_rows.shape[0])
        n = fluid_rows.shape[0]
        side_distance, wall_side = walls.extrapolation_table()
        beta_max = float(walls.beta_max)
        source = np.full(n_all, -1, dtype=np.int64)
        if walls.pressure_source is not None:
            source[~fluid] = walls.pressure_source[~fluid]
        pairs = (neighbours.indptr, neighbours.indices, operators.laplacian_weights, operators.gradient_weights, number, fluid_rows)
        # one pattern for the Laplacian and the dim gradient matrices of each field, so that
        # the compiled products read every index once (solver.operators._stacked_kernels)
        self._pressure = StackedOperators(*assemble_pressure(*pairs, source))
        self.pressure_laplacian = self._pressure.laplacian_matrix()
        self._velocity = StackedOperators(*assemble_velocity(*pairs, side_distance, wall_side, beta_max))
        self.velocity_laplacian = self._velocity.laplacian_matrix()
        wall_velocity = np.ascontiguousarray(walls.wall_velocity, dtype=np.float64)
        moving = bool(np.any(wall_velocity[~fluid]))
        if moving:
            laplacian_part, gradient_part = wall_parts(*pairs, side_distance, wall_side, beta_max, wall_velocity)
        else:
            laplacian_part, gradient_part = np.zeros((n, dim)), np.zeros((dim, n, dim))
        self.laplacian_wall_part = laplacian_part
        # [a][:, c]: wall part of ∂_a u_c
        self.gradient_wall_part = list(gradient_part)
        self._gradient_wall = gradient_part if moving else np.zeros((0, 0, 0))
        self._divergence_wall = sum(gradient_part[a][:, a] for a in range(dim)) if moving else None
        self._laplacian_wall = laplacian_part if moving else None
        self.n_fluid = n

    @functools.cached_property
    def _regions(self) -> tuple[int, np.ndarray]:
        # periodic axes and walls both leave the pressure defined up to a constant (one per
        # disconnected fluid region): singular
        return fluid_regions(self.pressure_laplacian)

    @property
    def n_regions(self) -> int:
        """Number of disconnected fluid regions, each with a pressure constant of its own (:func:`fluid_regions`)."""
        return self._regions[0]

    @property
    def pressure_regions(self) -> np.ndarray:
        """The fluid region of each unknown (:func:`fluid_regions`)."""
        return self._regions[1]

    @property
    def pressure_solver(self) -> LinearSolver:
        """The pressure Poisson solver, its hierarchy built on first use.

        Not in the constructor: a caller that builds the model from a stencil it then drops
        does not hold the stencil, the pair weights and the hierarchy's set-up all at once
        (on a 3D image the peak went from 5.7 to 4.9 KB per particle).
        """
        if self._shared is not None:
            return self._shared.pressure(self)
        if self._pressure_solver is None:
            self._pressure_solver = pressure_poisson_solver(
                self.pressure_laplacian,
                self._symmetric(self.pressure_laplacian),
                self._pressure_rtol,
                components=self.pressure_regions if self.n_regions > 1 else None,
            )
        return self._pressure_solver

    @property
    def pressure_operators(self) -> StackedOperators:
        """The pressure-like Laplacian and gradient (zero normal derivative at walls) on their CSR pattern."""
        return self._pressure

    @property
    def n_particles(self) -> int:
        """Number of fluid particles (the unknowns)."""
        return self.n_fluid

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return self._dim

    def helmholtz_solver(self, coefficient: float) -> LinearSolver | BlockJacobiCG:
        """Solver of (I - coefficient·∇²_u) u = b, built on first use for each coefficient.

        Its spectrum lies roughly in [1, 1 + c·max_i Σ_j |L_ij|] (Gershgorin). Where that
        bound is small (moderate Re·dx²/dt), diagonal scaling converges in a few cheap
        iterations: all velocity components together by :class:`BlockJacobiCG` when the
        matrix is symmetric, one at a time by BiCGSTAB otherwise. Beyond it, classical AMG.
        """
        if self._shared is not None:
            return self._shared.helmholtz(self, coefficient)
        solver = self._helmholtz.get(coefficient)
        if solver is None:
            spread = 1.0 + coefficient * float(abs(self.velocity_laplacian).sum(axis=1).max())
            method = "cg" if self._symmetric(self.velocity_laplacian) else "bicgstab"
            if spread <= JACOBI_CONDITION_LIMIT and method == "cg":
                diagonal = 1.0 - coefficient * self.velocity_laplacian.diagonal()
                solver = BlockJacobiCG(
                    lambda u, c=coefficient: self._helmholtz_product(c, u), diagonal, helmholtz_tolerance(self._rtol, "jacobi")
                )
            else:
                matrix = sp.identity(self.n_fluid, format="csr") - coefficient * self.velocity_laplacian
                preconditioner = "jacobi" if spread <= JACOBI_CONDITION_LIMIT else "ruge_stuben"
                # no history: uⁿ leaves a smooth error that CG removes in one or two iterations;
                # the best combination of earlier solutions leaves a rough one that takes 1-3.
                # AMG: the pressure solve's single compiled Gauss-Seidel sweeps and dense coarse
                # level (pyamg's symmetric sweeps were a third of a 3D image's step)
                options = HELMHOLTZ_AMG_OPTIONS if preconditioner == "ruge_stuben" else None
                solver = LinearSolver(
                    method, preconditioner, rtol=helmholtz_tolerance(self._rtol, preconditioner), amg_options=options
                )
                solver.set_matrix(matrix)
            self._helmholtz[coefficient] = solver
        return solver

    def _helmholtz_product(self, coefficient: float, u: np.ndarray) -> np.ndarray:
        """(I - c L) u_c for every row u_c of u (dim, n_fluid): the Helmholtz matrix without the walls' affine part."""
        if u.shape != (self.dim, self.n_fluid) or not u.flags.c_contiguous:
            raise ValueError(f"expected a C-contiguous ({self.dim}, {self.n_fluid}) block, got shape {u.shape}")
        velocity = self._velocity
        out = self._kernels.rows_product(velocity.indptr, velocity.indices, velocity.laplacian, u, np.empty_like(u))
        out *= -coefficient
        out += u
        return out

    def forget_solutions(self) -> None:
        """Drop the earlier solutions the linear solvers keep for their initial guesses."""
        if self._shared is not None:
            self._shared.forget_solutions()
        if self._pressure_solver is not None:
            self._pressure_solver.forget_solutions()

    def force(self, time: float) -> np.ndarray:
        """Body force on the fluid at ``time`` (zeros without one)."""
        if self.body_force is None:
            return np.zeros((self.n_fluid, self.dim))
        return np.asarray(self.body_force(time), dtype=np.float64)

    def gradient(self, p: np.ndarray) -> np.ndarray:
        """∇p of a pressure-like field (zero normal derivative at walls), (n_fluid, dim)."""
        pressure = self._pressure
        out = np.empty((self.n_fluid, self.dim))
        return self._kernels.gradient(pressure.indptr, pressure.indices, pressure.gradient, _field(p), out)

    def gradient_tensor(self, f: np.ndarray) -> np.ndarray:
        """∇f of every column of a pressure-like f (n_fluid, m) (zero normal derivative at walls): (n_fluid, m, dim)."""
        pressure, f = self._pressure, _field(f)
        return self._kernels.tensor_gradient(pressure.indptr, pressure.indices, pressure.gradient, f, np.empty((f.shape[0], f.shape[1], self.dim)))

    def velocity_gradient_tensor(self, u: np.ndarray) -> np.ndarray:
        """∇u of a velocity field u (n_fluid, dim) with the walls' no-slip extrapolation: [i, c, a] = ∂_a u_c."""
        velocity, u = self._velocity, _field(u)
        tensor = self._kernels.tensor_gradient(velocity.indptr, velocity.indices, velocity.gradient, u, np.empty((u.shape[0], self.dim, self.dim)))
        return tensor if self.walls is None else tensor + np.stack(self.gradient_wall_part, axis=-1)

    def velocity_gradient_of(self, u: np.ndarray, component: int) -> np.ndarray:
        """∇u_c with the walls' no-slip extrapolation, (n_fluid, dim)."""
        return self.velocity_gradient_tensor(u)[:, component, :]

    def divergence(self, u: np.ndarray) -> np.ndarray:
        """∇·u with the walls' no-slip extrapolation, (n_fluid,)."""
        velocity = self._velocity
        out = self._kernels.divergence(velocity.indptr, velocity.indices, velocity.gradient, _field(u), np.empty(self.n_fluid))
        return out if self._divergence_wall is None else out + self._divergence_wall

    def vector_laplacian(self, u: np.ndarray) -> np.ndarray:
        """∇²u component by component with the walls' no-slip extrapolation, (n_fluid, dim)."""
        velocity = self._velocity
        out = np.empty((self.n_fluid, self.dim))
        out = self._kernels.vector_product(velocity.indptr, velocity.indices, velocity.laplacian, _field(u), out)
        if self.mean_free_viscous:
            out -= out.mean(axis=0)
        return out if self._laplacian_wall is None else out + self._laplacian_wall

    def convection(self, u: np.ndarray) -> np.ndarray:
        """(u·∇)u, (n_fluid, dim)."""
        velocity = self._velocity
        out = np.empty((self.n_fluid, self.dim))
        return self._kernels.convection(velocity.indptr, velocity.indices, velocity.gradient, _field(u), self._gradient_wall, out)
