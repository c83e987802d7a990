"""The Lagrangian frame: particles that move with the flow, with particle shifting.

Du/Dt = -∇p + ν ∇²u + f, ∇·u = 0, dx/dt = u, on fully periodic fluid particles of fixed,
equal volumes. There is no convective term: the particles carry the velocity. Every step
rebuilds the neighbour lists, operators and matrices on the particles' new configuration,
while the AMG hierarchies (and Jacobi scalings) live on in one set of :class:`LinearSolver`
objects that take each step's matrices and rebuild a hierarchy only once it stops converging
fast (the particle count never changes).

One step from (xⁿ, uⁿ, pⁿ), all fields carried by the particles:

1. Predict the new configuration: x̂ = xⁿ + Δt [(1 + ω/2) uⁿ - (ω/2) uⁿ⁻¹], ω = Δt/Δtⁿ⁻¹
   (Adams–Bashforth 2; forward Euler x̂ = xⁿ + Δt uⁿ for the first-order schemes).
2. Build the model M̂ on x̂ and take the step there, so that ∇·uⁿ⁺¹ = 0 holds on the
   configuration the particles end up in. ``explicit`` and ``implicit1`` are the registered
   schemes with the convective term zero. ``implicit2`` is Crank–Nicolson along the
   trajectories: each term averages its old-configuration value (kept from the last step on
   Mⁿ) with the new one on M̂,

       (u* - uⁿ)/Δt = -½ (∇pⁿ|Mⁿ + ∇̂pⁿ) + (ν/2)(∇²uⁿ|Mⁿ + ∇̂²u*) + fⁿ⁺½,
       ∇̂²φ = ∇̂·u*/Δt,  uⁿ⁺¹ = u* - Δt ∇̂φ,  pⁿ⁺¹ = pⁿ + φ - (ν/2) ∇̂·u*.

   The applied pressure force is ∇̂pⁿ⁺¹ - ½(∇̂pⁿ - ∇pⁿ|Mⁿ): the trapezoid between the two
   configurations up to a gradient on M̂, which the projection absorbs. Using ∇̂pⁿ alone
   misses the change of a carried field's gradient as the particles move, (∇u)ᵀ∇p Δt, which
   is not a gradient and costs an O(Δt) global error; the plain trapezoid ½(∇pⁿ + ∇̂pⁿ⁺¹)
   would leave an undamped (-1)ⁿ pressure mode.
3. Shift (Lind et al. 2012): δx_i = -D ∇C_i, ∇C_i = Σ_j V_j ∇W_ij, D = A h U_max Δt, capped
   at ``max_shift`` spacings, and Taylor-correct every carried field f_i ← f_i + δx_i·∇f_i
   with the corrected gradient on M̂: u, p, φ, uⁿ (for the extrapolation) and the kept
   old-configuration terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solver._jit import jit
from solver.box import Box
from solver.flow.model import JACOBI_CONDITION_LIMIT, BodyForce, FlowModel
from solver.flow.schemes import TIME_SCHEMES, _solve_helmholtz, _solve_poisson
from solver.flow.state import DivergedError, FlowState, StepInfo
from solver.kernels import Kernel
from solver.linalg import LinearSolver
from solver.operators import Stencil, make_operators


@jit
def _with_diagonal(indptr, indices, weights):  # pragma: no cover - compiled
    """CSR arrays of pair weights (n_pairs, m) with each row's diagonal -Σ_j w_ij inserted in order."""
    n, m = indptr.shape[0] - 1, weights.shape[1]
    out_indptr = np.empty(n + 1, dtype=np.int32)
    out_indices = np.empty(indices.shape[0] + n, dtype=np.int32)
    data = np.empty((m, indices.shape[0] + n))
    for i in range(n + 1):
        out_indptr[i] = indptr[i] + i
    for i in range(n):
        out = out_indptr[i]
        diagonal = -1
        for k in range(indptr[i], indptr[i + 1]):
            if diagonal < 0 and indices[k] > i:
                diagonal = out
                out += 1
            out_indices[out] = indices[k]
            for c in range(m):
                data[c, out] = weights[k, c]
            out += 1
        if diagonal < 0:
            diagonal = out
        out_indices[diagonal] = i
        for c in range(m):
            total = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                total += weights[k, c]
            data[c, diagonal] = -total
    return out_indptr, out_indices, data


class LagrangianModel(FlowModel):
    """A :class:`FlowModel` on one configuration of moving, fully periodic fluid particles.

    No convective term; the matrices share one CSR structure built straight from the
    neighbour list (no COO sort), and the linear solvers are handed in so that their
    hierarchies carry over from step to step.

    Parameters
    ----------
    stencil
        The stencil of the current configuration (every particle fluid).
    reynolds
        Re; ν = 1/Re.
    operators
        ``standard`` or ``corrected``.
    pressure_solver
        The frame's pressure solver (singular), given this model's Laplacian.
    helmholtz
        The frame's Helmholtz solvers by coefficient, shared between models.
    helmholtz_method
        Krylov method of the Helmholtz solves.
    body_force
        f(t) returning (N, dim), or None.
    rtol
        Relative tolerance of every linear solve.
    """

    def __init__(
        self,
        stencil: Stencil,
        reynolds: float,
        operators: str,
        pressure_solver: LinearSolver,
        helmholtz: dict[float, LinearSolver],
        helmholtz_method: str,
        body_force: BodyForce | None = None,
        rtol: float = 1e-9,
    ) -> None:
        # FlowModel.__init__ is not called: it would assemble through COO with walls and
        # build new solvers; every attribute its methods read is set here instead.
        self.stencil, self.viscosity, self.walls, self.body_force = stencil, 1.0 / float(reynolds), None, body_force
        self.operators = make_operators(stencil, operators)
        n, dim = stencil.n_particles, stencil.dim
        weights = np.column_stack([self.operators.laplacian_weights, self.operators.gradient_weights])
        indptr, indices, data = _with_diagonal(stencil.neighbours.indptr, stencil.neighbours.indices, weights)
        matrices = [sp.csr_matrix((data[c], indices, indptr), shape=(n, n)) for c in range(dim + 1)]
        for matrix in matrices:
            matrix.has_sorted_indices = True
        self.fluid, self.n_fluid = np.ones(n, dtype=bool), n
        self.pressure_laplacian = self.velocity_laplacian = matrices[0]
        self.pressure_gradient = self.velocity_gradient = matrices[1:]
        self.laplacian_wall_part = np.zeros((n, dim))
        self.gradient_wall_part = [np.zeros((n, dim)) for _ in range(dim)]
        self.pressure_solver = pressure_solver
        pressure_solver.set_matrix(self.pressure_laplacian)
        self._helmholtz, self._helmholtz_method, self._rtol = helmholtz, helmholtz_method, rtol
        self._updated: set[float] = set()

    def helmholtz_solver(self, coefficient: float) -> LinearSolver:
        """The shared solver of (I - coefficient·∇²) u = b, given this configuration's matrix."""
        matrix = sp.identity(self.n_fluid, format="csr") - coefficient * self.velocity_laplacian
        solver = self._helmholtz.get(coefficient)
        if solver is None:
            spread = 1.0 + coefficient * float(abs(self.velocity_laplacian).sum(axis=1).max())
            preconditioner = "jacobi" if spread <= JACOBI_CONDITION_LIMIT else "ruge_stuben"
            solver = LinearSolver(self._helmholtz_method, preconditioner, rtol=self._rtol)
            self._helmholtz[coefficient] = solver
        if coefficient not in self._updated:
            # a diagonal scaling costs nothing to refresh; an AMG hierarchy is kept
            solver.set_matrix(matrix, rebuild=solver.preconditioner == "jacobi")
            self._updated.add(coefficient)
        return solver

    def convection(self, u: np.ndarray) -> np.ndarray:
        """Zero: moving particles carry (u·∇)u."""
        return np.zeros_like(u)

    def gradient_tensor(self, f: np.ndarray) -> np.ndarray:
        """∇f of every column of f (N, m): shape (N, m, dim)."""
        return np.stack([matrix @ f for matrix in self.pressure_gradient], axis=-1)

    def concentration_gradient(self) -> np.ndarray:
        """∇C_i = Σ_j V_j ∇W_ij, zero on a uniform lattice, (N, dim)."""
        neighbours, stencil = self.stencil.neighbours, self.stencil
        return np.stack(
            [np.bincount(neighbours.row_of_pairs(), stencil.grad_w[:, a] * stencil.volume[neighbours.indices], minlength=self.n_fluid)
             for a in range(self.dim)],
            axis=1,
        )


@dataclass
class LagrangianState(FlowState):
    """A flow state on moving particles.

    Attributes
    ----------
    positions
        (N, dim) particle positions, inside the box.
    previous_velocity
        uⁿ⁻¹ at the particles (for the position extrapolation), or None at the start.
    previous_dt
        The step that produced this state (0 at the start).
    old_pressure_gradient, old_viscous
        ∇p and ∇²u on the configuration this state was projected on (``implicit2``).
    """

    positions: np.ndarray | None = None
    previous_velocity: np.ndarray | None = None
    previous_dt: float = 0.0
    old_pressure_gradient: np.ndarray | None = None
    old_viscous: np.ndarray | None = None


class LagrangianFrame:
    """Moves fully periodic fluid particles with the flow, with shifting; one model per step.

    Parameters
    ----------
    box
        The periodic domain.
    volume
        (N,) particle volumes, fixed.
    h
        Smoothing length.
    kernel
        The kernel (name or :class:`Kernel`).
    reynolds
        Re.
    operators
        ``standard`` or ``corrected``.
    shifting
        Whether particles are shifted (Lind et al. 2012).
    shift_coefficient
        A in D = A h U_max Δt.
    max_shift
        Largest shift of one step, in particle spacings.
    body_force
        f(t) returning (N, dim), or None.
    rtol
        Relative tolerance of every linear solve.
    """

    def __init__(
        self,
        box: Box,
        volume: np.ndarray,
        h: float,
        kernel: str | Kernel,
        reynolds: float,
        operators: str = "corrected",
        shifting: bool = True,
        shift_coefficient: float = 2.0,
        max_shift: float = 0.2,
        body_force: BodyForce | None = None,
        rtol: float = 1e-9,
    ) -> None:
        if not all(box.periodic):
            raise ValueError("the Lagrangian frame supports fully periodic boxes only (walls are not implemented)")
        if not (np.isfinite(reynolds) and reynolds > 0):
            raise ValueError(f"Re must be a finite number > 0, got {reynolds!r}")
        self.box, self.volume, self.h, self.kernel = box, np.asarray(volume, dtype=np.float64), float(h), kernel
        self.reynolds, self.family, self.body_force, self.rtol = float(reynolds), operators, body_force, rtol
        self.shifting, self.shift_coefficient = bool(shifting), float(shift_coefficient)
        self.spacing = (box.volume / self.volume.shape[0]) ** (1.0 / box.dim)
        self.max_shift = float(max_shift) * self.spacing
        # the corrected Laplacian of disordered particles is not symmetric; decided once so
        # that one solver (and its hierarchy) serves every step
        method = "cg" if operators == "standard" else "bicgstab"
        self.pressure_solver = LinearSolver(method, "ruge_stuben", singular=True, rtol=rtol)
        self._helmholtz: dict[float, LinearSolver] = {}
        self._helmholtz_method = method
        self.n_models = 0

    def model(self, positions: np.ndarray) -> LagrangianModel:
        """The model on ``positions``, sharing the frame's solvers."""
        if not np.all(np.isfinite(positions)):
            raise DivergedError(-1, "non-finite particle positions")
        stencil = Stencil.build(positions, self.volume, self.box, self.h, self.kernel)
        self.n_models += 1
        return LagrangianModel(
            stencil, self.reynolds, self.family, self.pressure_solver, self._helmholtz, self._helmholtz_method,
            self.body_force, self.rtol,
        )

    def start(self, positions: np.ndarray, velocity: np.ndarray, pressure: np.ndarray, time: float = 0.0) -> LagrangianState:
        """The initial state; the old-configuration terms come from a model on ``positions``."""
        positions = self.box.wrap(positions)
        model = self.model(positions)
        return LagrangianState(
            np.array(velocity, dtype=np.float64), np.array(pressure, dtype=np.float64), time, 0, positions=positions,
            old_pressure_gradient=model.gradient(pressure), old_viscous=model.vector_laplacian(velocity),
        )

    def step(self, scheme: str, state: LagrangianState, dt: float) -> tuple[LagrangianState, StepInfo]:
        """One step of ``scheme`` (see the module docstring); raises DivergedError."""
        u = state.velocity
        if scheme == "implicit2":
            if state.previous_velocity is None or state.previous_dt <= 0:
                drift = u
            else:
                ratio = dt / state.previous_dt
                drift = (1.0 + 0.5 * ratio) * u - 0.5 * ratio * state.previous_velocity
        else:
            drift = u
        positions = self.box.wrap(state.positions + dt * drift)
        try:
            model = self.model(positions)
        except DivergedError as error:
            raise DivergedError(state.step + 1, error.reason) from None
        if scheme == "implicit2":
            new, info = self._crank_nicolson(model, state, dt)
        else:
            new, info = TIME_SCHEMES[scheme].step(model, state, dt)
        carried = {
            "velocity": new.velocity,
            "pressure": new.pressure[:, None],
            "previous_velocity": u,
            "old_pressure_gradient": model.gradient(new.pressure),
            "old_viscous": model.vector_laplacian(new.velocity),
        }
        if new.increment is not None:
            carried["increment"] = new.increment[:, None]
        if self.shifting:
            shift = self.shift(model, new.velocity, dt)
            for name, field in carried.items():
                carried[name] = field + np.einsum("id,imd->im", shift, model.gradient_tensor(field))
            positions = self.box.wrap(positions + shift)
        increment = carried["increment"][:, 0] if "increment" in carried else None
        shifted = LagrangianState(
            carried["velocity"], carried["pressure"][:, 0], new.time, new.step, increment=increment, positions=positions,
            previous_velocity=carried["previous_velocity"], previous_dt=dt,
            old_pressure_gradient=carried["old_pressure_gradient"], old_viscous=carried["old_viscous"],
        )
        return shifted, info

    def shift(self, model: LagrangianModel, velocity: np.ndarray, dt: float) -> np.ndarray:
        """δx_i = -A h U_max Δt ∇C_i, each capped at ``max_shift`` (Lind et al. 2012)."""
        speed = float(np.sqrt((velocity**2).sum(axis=1)).max())
        shift = -self.shift_coefficient * self.h * speed * dt * model.concentration_gradient()
        length = np.sqrt((shift**2).sum(axis=1))
        too_far = length > self.max_shift
        shift[too_far] *= (self.max_shift / length[too_far])[:, None]
        return shift

    @staticmethod
    def _crank_nicolson(model: LagrangianModel, state: LagrangianState, dt: float) -> tuple[FlowState, StepInfo]:
        """Crank–Nicolson along the trajectories, rotational incremental pressure correction."""
        u, p, nu = state.velocity, state.pressure, model.viscosity
        pressure_force = 0.5 * (state.old_pressure_gradient + model.gradient(p))
        rhs = u + dt * (-pressure_force + 0.5 * nu * state.old_viscous + model.force(state.time + 0.5 * dt))
        intermediate, helmholtz = _solve_helmholtz(model, 0.5 * dt * nu, rhs, u, state.step)
        divergence = model.divergence(intermediate)
        guess = np.zeros_like(p) if state.increment is None else state.increment
        increment, poisson = _solve_poisson(model, divergence / dt, guess, state.step)
        velocity = intermediate - dt * model.gradient(increment)
        pressure = p + increment - 0.5 * nu * divergence
        return FlowState(velocity, pressure, state.time + dt, state.step + 1, increment=increment), StepInfo(helmholtz, poisson)
