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

from typing import Callable

import numpy as np
import scipy.sparse as sp

from solver.flow.boundaries import Walls
from solver.linalg import LinearSolver
from solver.operators import Stencil, make_operators
from solver.operators.assembly import pair_matrix

BodyForce = Callable[[float], np.ndarray]

#: Largest Gershgorin estimate of a Helmholtz matrix's condition number solved with diagonal
#: scaling instead of AMG (about √100·10 = 100 cheap iterations at the very worst).
JACOBI_CONDITION_LIMIT = 100.0

#: Relative residual ‖b - Lφ‖/‖b‖ of the pressure Poisson solve, b = ∇·u*/Δt. The unknown is
#: the increment φ, warm-started from the previous one (initial residual about 1e-3 of ‖b‖
#: after the first steps), and the velocity sees it only through Δt ∇φ. Measured: the
#: Taylor–Green error (nx 50, implicit2) is the same to 7 digits for 1e-5, 1e-6 and 1e-9; on
#: the 160 000-particle lattice 1e-7 needs 4 iterations a step where 1e-9 needs 6. 1e-6 saves
#: no further iteration there and lets the spurious w of the extruded 3D vortex reach 1e-10
#: (5e-12 at 1e-7).
POISSON_RTOL = 1e-7

_GAUSS_SEIDEL = {"presmoother": ("gauss_seidel", {"sweep": "forward"}), "postsmoother": ("gauss_seidel", {"sweep": "backward"})}

#: Preconditioner of the pressure Poisson solve by Krylov method: (name, pyamg options, cycle).
#: Both use one forward Gauss–Seidel sweep before and one backward after the coarse correction
#: (symmetric, as CG needs; pyamg's default symmetric sweeps cost twice as much for ~1 iteration
#: in 8) and a dense coarsest level of up to 500 unknowns (pyamg: 10; fewer levels, whose
#: per-level overhead dominates there). Symmetric Laplacian (the lattice), CG: classical AMG.
#: Nonsymmetric corrected Laplacian, BiCGSTAB: smoothed aggregation with an energy-minimising
#: prolongator and a W-cycle (operator complexity 1.04 against classical AMG's 1.24; at
#: N = 1e6, 11 iterations against 14, about half the work, and 9 -> 11 iterations from
#: N = 1e4 to 1e6 against 7 -> 14); benchmarks/flow.py measures both.
POISSON_PRECONDITIONERS: dict[str, tuple[str, dict, str]] = {
    "cg": ("ruge_stuben", {**_GAUSS_SEIDEL, "max_coarse": 500}, "V"),
    "bicgstab": ("smoothed_aggregation", {**_GAUSS_SEIDEL, "smooth": "energy", "improve_candidates": None, "max_coarse": 500}, "W"),
}


def poisson_solver(method: str, rtol: float) -> LinearSolver:
    """The pressure Poisson solver (singular: constant null space) for ``method`` cg or bicgstab."""
    preconditioner, options, cycle = POISSON_PRECONDITIONERS[method]
    return LinearSolver(method, preconditioner, singular=True, rtol=rtol, amg_options=options, cycle=cycle)


class FlowModel:
    """Operators, matrices and linear solvers of one Eulerian flow problem.

    Parameters
    ----------
    stencil
        The stencil of all particles, fluid and wall.
    reynolds
        Re; the kinematic viscosity is 1/Re.
    operators
        Operator family, ``standard`` or ``corrected``.
    body_force
        f(t) returning (n_fluid, dim), or None.
    walls
        The wall particles and their velocities; None when every particle is fluid.
    rtol
        Relative tolerance of the Helmholtz (velocity) solves.
    pressure_rtol
        Relative tolerance of the pressure Poisson solve (see :data:`POISSON_RTOL`).
    """

    def __init__(
        self,
        stencil: Stencil,
        reynolds: float,
        operators: str = "corrected",
        body_force: BodyForce | None = None,
        walls: Walls | None = None,
        rtol: float = 1e-9,
        pressure_rtol: float = POISSON_RTOL,
    ) -> None:
        if not (np.isfinite(reynolds) and reynolds > 0):
            raise ValueError(f"Re must be a finite number > 0, got {reynolds!r}")
        self.stencil = stencil
        self.viscosity = 1.0 / float(reynolds)
        self.operators = make_operators(stencil, operators)
        self.walls = walls
        self.body_force = body_force
        self._assemble()
        method = "cg" if self._symmetric(self.pressure_laplacian) else "bicgstab"
        # periodic axes and walls both leave the pressure defined up to a constant: singular.
        self.pressure_solver = poisson_solver(method, pressure_rtol)
        self.pressure_solver.set_matrix(self.pressure_laplacian)
        self._helmholtz: dict[float, LinearSolver] = {}
        self._helmholtz_method = "cg" if self._symmetric(self.velocity_laplacian) else "bicgstab"
        self._rtol = rtol

    @staticmethod
    def _symmetric(matrix: sp.csr_matrix) -> bool:
        # the corrected Laplacian is symmetric too where every neighbourhood is the same (the
        # lattice); CG then needs half the work of BiCGSTAB per iteration
        return bool(abs(matrix - matrix.T).max() <= 1e-12 * abs(matrix).max())

    def _assemble(self) -> None:
        stencil, walls = self.stencil, self.walls
        n_all = stencil.n_particles
        fluid = np.ones(n_all, dtype=bool) if walls is None else walls.fluid
        self.fluid = fluid
        number = np.full(n_all, -1, dtype=np.int64)
        number[fluid] = np.arange(int(fluid.sum()))
        n = int(fluid.sum())
        rows_all = stencil.neighbours.row_of_pairs()
        keep = fluid[rows_all]
        rows, columns = rows_all[keep], stencil.neighbours.indices[keep]
        laplacian = self.operators.laplacian_weights[keep]
        gradient = self.operators.gradient_weights[keep]
        to_fluid = fluid[columns]
        to_wall = ~to_fluid
        factor = np.ones(rows.shape[0])
        if walls is not None:
            factor[to_wall] = walls.extrapolation_factor(rows[to_wall], columns[to_wall])
        i_f, j_f = number[rows[to_fluid]], number[columns[to_fluid]]
        i_w = number[rows[to_wall]]
        wall_velocity = np.zeros((0, stencil.dim)) if walls is None else walls.wall_velocity[columns[to_wall]]

        def fluid_sum(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
            return np.bincount(number[rows[mask]], values[mask], minlength=n)

        # pressure: zero normal derivative; a wall pair reads its mirror fluid particle, or
        # drops out when there are no mirrors
        if walls is not None and walls.pressure_source is not None:
            source = number[walls.pressure_source[columns]]
            pressure_columns = np.where(to_fluid, number[columns], source)
            pressure_pairs = np.ones(rows.shape[0], dtype=bool)
        else:
            pressure_columns, pressure_pairs = number[columns], to_fluid
        i_p, j_p = number[rows[pressure_pairs]], pressure_columns[pressure_pairs]
        self.pressure_laplacian = pair_matrix(i_p, j_p, laplacian[pressure_pairs], -fluid_sum(laplacian, pressure_pairs), n)
        self.pressure_gradient = [
            pair_matrix(i_p, j_p, gradient[pressure_pairs, a], -fluid_sum(gradient[:, a], pressure_pairs), n)
            for a in range(stencil.dim)
        ]
        # velocity: wall pairs weighted by β against the wall velocity
        scaled_laplacian = laplacian * factor
        self.velocity_laplacian = pair_matrix(
            i_f, j_f, laplacian[to_fluid], -fluid_sum(laplacian, to_fluid) - fluid_sum(scaled_laplacian, to_wall), n
        )
        self.laplacian_wall_part = np.stack(
            [np.bincount(i_w, scaled_laplacian[to_wall] * wall_velocity[:, c], minlength=n) for c in range(stencil.dim)], axis=1
        )
        self.velocity_gradient = []
        self.gradient_wall_part = []  # [a][:, c]: wall part of ∂_a u_c
        for a in range(stencil.dim):
            scaled = gradient[:, a] * factor
            self.velocity_gradient.append(
                pair_matrix(i_f, j_f, gradient[to_fluid, a], -fluid_sum(gradient[:, a], to_fluid) - fluid_sum(scaled, to_wall), n)
            )
            self.gradient_wall_part.append(
                np.stack([np.bincount(i_w, scaled[to_wall] * wall_velocity[:, c], minlength=n) for c in range(stencil.dim)], axis=1)
            )
        self.n_fluid = n

    @property
    def n_particles(self) -> int:
        """Number of fluid particles (the unknowns)."""
        return self.n_fluid

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return self.stencil.dim

    def helmholtz_solver(self, coefficient: float) -> LinearSolver:
        """Solver of (I - coefficient·∇²_u) u = b, built on first use for each coefficient.

        Its spectrum lies roughly in [1, 1 + c·max_i Σ_j |L_ij|] (Gershgorin). Where that
        bound is small (moderate Re·dx²/dt), diagonal scaling converges in a few cheap
        iterations; otherwise classical AMG is used.
        """
        solver = self._helmholtz.get(coefficient)
        if solver is None:
            matrix = sp.identity(self.n_fluid, format="csr") - coefficient * self.velocity_laplacian
            spread = 1.0 + coefficient * float(abs(self.velocity_laplacian).sum(axis=1).max())
            preconditioner = "jacobi" if spread <= JACOBI_CONDITION_LIMIT else "ruge_stuben"
            solver = LinearSolver(self._helmholtz_method, preconditioner, rtol=self._rtol)
            solver.set_matrix(matrix)
            self._helmholtz[coefficient] = solver
        return solver

    def force(self, time: float) -> np.ndarray:
        """Body force on the fluid at ``time`` (zeros without one)."""
        if self.body_force is None:
            return np.zeros((self.n_fluid, self.dim))
        return np.asarray(self.body_force(time), dtype=np.float64)

    def gradient(self, p: np.ndarray) -> np.ndarray:
        """∇p of a pressure-like field (zero normal derivative at walls), (n_fluid, dim)."""
        return np.stack([matrix @ p for matrix in self.pressure_gradient], axis=1)

    def velocity_gradient_of(self, u: np.ndarray, component: int) -> np.ndarray:
        """∇u_c with the walls' no-slip extrapolation, (n_fluid, dim)."""
        return np.stack(
            [self.velocity_gradient[a] @ u[:, component] + self.gradient_wall_part[a][:, component] for a in range(self.dim)],
            axis=1,
        )

    def divergence(self, u: np.ndarray) -> np.ndarray:
        """∇·u with the walls' no-slip extrapolation, (n_fluid,)."""
        return sum(self.velocity_gradient[a] @ u[:, a] + self.gradient_wall_part[a][:, a] for a in range(self.dim))

    def vector_laplacian(self, u: np.ndarray) -> np.ndarray:
        """∇²u component by component with the walls' no-slip extrapolation, (n_fluid, dim)."""
        return self.velocity_laplacian @ u + self.laplacian_wall_part

    def convection(self, u: np.ndarray) -> np.ndarray:
        """(u·∇)u, (n_fluid, dim)."""
        return np.stack([np.einsum("ib,ib->i", u, self.velocity_gradient_of(u, c)) for c in range(self.dim)], axis=1)
