"""Time schemes for incompressible SPH, registered by name (docs/design.md).

| name | viscous term | pressure | order |
| explicit | explicit (Cummins & Rudman 1999) | projection, Poisson for p^{n+1} | 1 |
| implicit1 | backward Euler Helmholtz | incremental, rotational (see ImplicitEulerScheme) | 1 |
| implicit2 | Crank–Nicolson Helmholtz | incremental, rotational (Hosseini & Feng 2011) | 2 |

On fixed particles the convective term (u·∇)u is explicit: forward Euler in the first-order
schemes, second-order Adams–Bashforth in ``implicit2``.
"""

from __future__ import annotations

import numpy as np

from solver.flow.model import FlowModel
from solver.flow.state import DivergedError, FlowState, StepInfo
from solver.linalg.block_cg import BlockJacobiCG
from solver.registry import Registry


class TimeScheme:
    """One step of a projection scheme: ``step(model, state, dt) -> (state, info)``."""

    name = ""
    order = 0
    #: Whether the viscous term is explicit, which limits dt to about 0.1 h² Re.
    viscous_explicit = False

    def step(self, model: FlowModel, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]:
        raise NotImplementedError


TIME_SCHEMES: Registry[TimeScheme] = Registry("time scheme")  # filled at the end of this module


def _solve_helmholtz(model: FlowModel, coefficient: float, rhs: np.ndarray, guess: np.ndarray, step: int):
    """(I - c ∇²) u = rhs, where ∇²u = L u + (the walls' affine part).

    With ``model.mean_free_viscous`` ∇²u = L u - mean(L u) (no walls). Since L 1 = 0, the
    solution of (I - c(L - 11ᵀL/N)) u = rhs is that of (I - c L) u = rhs shifted by the
    constant that gives it the mean of rhs.
    """
    solution, iterations = _solve_helmholtz_matrix(model, coefficient, rhs, guess, step)
    if model.mean_free_viscous:
        solution += rhs.mean(axis=0) - solution.mean(axis=0)
    return solution, iterations


def _solve_helmholtz_matrix(model: FlowModel, coefficient: float, rhs: np.ndarray, guess: np.ndarray, step: int):
    solver = model.helmholtz_solver(coefficient)
    rhs = rhs + coefficient * model.laplacian_wall_part
    if isinstance(solver, BlockJacobiCG):
        solution, info = solver.solve(rhs, guess)
        if not info.converged:
            raise DivergedError(step, f"Helmholtz solve did not converge (relative residual {info.residual:.1e})")
        return solution, info.iterations
    solution = np.empty_like(rhs)
    iterations = 0
    for axis in range(model.dim):
        solution[:, axis], info = solver.solve(rhs[:, axis], x0=guess[:, axis])
        iterations += info.iterations
        if not info.converged:
            raise DivergedError(step, f"Helmholtz solve did not converge (relative residual {info.residual:.1e})")
    return solution, iterations


def _project(model: FlowModel, intermediate: np.ndarray, dt: float, step: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The orthogonal projection of u* (:meth:`FlowModel.project`): velocity, pressure, iterations."""
    try:
        return model.project(intermediate, dt)
    except DivergedError as error:
        raise DivergedError(step, error.reason) from None


def _solve_poisson(model: FlowModel, rhs: np.ndarray, guess: np.ndarray, step: int):
    solution, info = model.pressure_solver.solve(rhs, x0=guess)
    if not info.converged:
        raise DivergedError(step, f"pressure Poisson solve did not converge (relative residual {info.residual:.1e})")
    return solution, info.iterations


class ExplicitScheme(TimeScheme):
    """Cummins & Rudman (1999): explicit viscous and convective terms, then projection."""

    name, order, viscous_explicit = "explicit", 1, True

    def step(self, model: FlowModel, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]:
        u = state.velocity
        rhs = model.viscosity * model.vector_laplacian(u) + model.force(state.time) - model.convection(u)
        intermediate = u + dt * rhs
        pressure, poisson = _solve_poisson(model, model.divergence(intermediate) / dt, state.pressure, state.step)
        velocity = intermediate - dt * model.gradient(pressure)
        return FlowState(velocity, pressure, state.time + dt, state.step + 1), StepInfo(0, poisson)


class ImplicitEulerScheme(TimeScheme):
    """Backward-Euler Helmholtz with incremental pressure correction in rotational form.

    1. (u* - uⁿ)/Δt = -∇pⁿ + ν ∇²u* + fⁿ⁺¹ - [(u·∇)u]ⁿ
    2. ∇²φ = ∇·u*/Δt
    3. uⁿ⁺¹ = u* - Δt ∇φ,  pⁿ⁺¹ = pⁿ + φ - ν ∇·u*

    A non-incremental projection (∇²pⁿ⁺¹ = ∇·u*/Δt with no -∇pⁿ in step 1) would be simpler,
    but its steady state is not the steady Stokes solution: u* = u + Δt ∇p at steady state,
    so the viscous term acts on u + Δt ∇p, an error Δt ν ∇²∇p that is large wherever a pressure
    gradient balances the forcing. Measured on ek_corners (nx = 32, gravity past blocks): the
    steady flow rate was 0.148, 0.135 and 0.122 for Δt = 7.8e-3, 4e-4 and 1e-4, against 0.108
    from ``implicit2``. The incremental form keeps backward Euler's damping and first order and
    has the exact discrete steady state (φ = 0 there).

    With ``model.projection == "orthogonal"`` (disordered particles, :class:`FlowModel`)
    steps 2 and 3 are the orthogonal projection uⁿ⁺¹ = u* + Δt Dᵀφ, D Dᵀφ = -∇·u*/Δt,
    pⁿ⁺¹ = φ, and step 1 has no -∇pⁿ (non-incremental): with the consistent but
    non-adjoint D and G of disordered particles, the incremental projection amplifies
    (spectral radius of the step 1.1-1.4 standard, 2-19 corrected, nx 16-20, 0.3 dx);
    the orthogonal one is 1 (the mean flow) at every Δt (``tests/solver/test_disorder_stability.py``).
    """

    name, order = "implicit1", 1

    def step(self, model: FlowModel, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]:
        u, p = state.velocity, state.pressure
        if model.projection == "orthogonal":
            rhs = u + dt * (model.force(state.time + dt) - model.convection(u))
            intermediate, helmholtz = _solve_helmholtz(model, dt * model.viscosity, rhs, u, state.step)
            velocity, pressure, poisson = _project(model, intermediate, dt, state.step)
            return FlowState(velocity, pressure, state.time + dt, state.step + 1), StepInfo(helmholtz, poisson)
        rhs = u + dt * (model.force(state.time + dt) - model.convection(u) - model.gradient(p))
        intermediate, helmholtz = _solve_helmholtz(model, dt * model.viscosity, rhs, u, state.step)
        divergence = model.divergence(intermediate)
        guess = np.zeros_like(p) if state.increment is None else state.increment
        increment, poisson = _solve_poisson(model, divergence / dt, guess, state.step)
        velocity = intermediate - dt * model.gradient(increment)
        pressure = p + increment - model.viscosity * divergence
        new = FlowState(velocity, pressure, state.time + dt, state.step + 1, increment=increment)
        return new, StepInfo(helmholtz, poisson)


class CrankNicolsonScheme(TimeScheme):
    """Crank–Nicolson Helmholtz with incremental pressure correction in rotational form.

    1. (u* - uⁿ)/Δt = -∇pⁿ + (ν/2) ∇²(u* + uⁿ) + fⁿ⁺½ - [(u·∇)u]ⁿ⁺½ (Adams–Bashforth)
    2. ∇²φ = ∇·u*/Δt
    3. uⁿ⁺¹ = u* - Δt ∇φ,  pⁿ⁺¹ = pⁿ + φ - (ν/2) ∇·u*

    With ``model.projection == "orthogonal"``: as in :class:`ImplicitEulerScheme`, step 1
    without -∇pⁿ and the orthogonal projection for steps 2 and 3.
    """

    name, order = "implicit2", 2

    def step(self, model: FlowModel, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]:
        u, p = state.velocity, state.pressure
        convection = model.convection(u)
        previous = convection if state.convection is None else state.convection
        extrapolated = 1.5 * convection - 0.5 * previous
        if model.projection == "orthogonal":
            explicit = 0.5 * model.viscosity * model.vector_laplacian(u)
            rhs = u + dt * (explicit + model.force(state.time + 0.5 * dt) - extrapolated)
            intermediate, helmholtz = _solve_helmholtz(model, 0.5 * dt * model.viscosity, rhs, u, state.step)
            velocity, pressure, poisson = _project(model, intermediate, dt, state.step)
            new = FlowState(velocity, pressure, state.time + dt, state.step + 1, convection=convection)
            return new, StepInfo(helmholtz, poisson)
        explicit = -model.gradient(p) + 0.5 * model.viscosity * model.vector_laplacian(u)
        rhs = u + dt * (explicit + model.force(state.time + 0.5 * dt) - extrapolated)
        intermediate, helmholtz = _solve_helmholtz(model, 0.5 * dt * model.viscosity, rhs, u, state.step)
        divergence = model.divergence(intermediate)
        guess = np.zeros_like(p) if state.increment is None else state.increment
        increment, poisson = _solve_poisson(model, divergence / dt, guess, state.step)
        velocity = intermediate - dt * model.gradient(increment)
        pressure = p + increment - 0.5 * model.viscosity * divergence
        new = FlowState(velocity, pressure, state.time + dt, state.step + 1, convection=convection, increment=increment)
        return new, StepInfo(helmholtz, poisson)


for _scheme in (ExplicitScheme(), ImplicitEulerScheme(), CrankNicolsonScheme()):
    TIME_SCHEMES.add(_scheme.name, _scheme)
