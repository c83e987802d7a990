"""The one projection step of every time scheme and frame (docs/design.md, "Time schemes").

A step from (uⁿ, pⁿ) builds the intermediate velocity u* from a θ-weighted viscous term,
then projects it:

    (u* - uⁿ)/Δt = -[θ ∇̂pⁿ + (1-θ) ∇pⁿ] + ν [θ ∇̂²u* + (1-θ) ∇²uⁿ] + f(tⁿ + c Δt) - C,

    incremental:      ∇̂²φ = ∇̂·u*/Δt,  uⁿ⁺¹ = u* - Δt ∇̂φ,  pⁿ⁺¹ = pⁿ + φ - θ ν ∇̂·u*
    non-incremental:  the -∇p term left out of u*, then ∇̂²pⁿ⁺¹ = ∇̂·u*/Δt, uⁿ⁺¹ = u* - Δt ∇̂pⁿ⁺¹

The hatted operators are those of the model the step projects on (``model``); the others act
on the configuration of uⁿ. On fixed particles both are the same model; a frame of moving
particles passes the old configuration's terms ∇pⁿ and ∇²uⁿ, kept from the previous step.
C is the convective term extrapolated by the scheme (:func:`extrapolate`), absent where the
particles carry it. With a model whose ``projection`` is ``orthogonal`` (disordered periodic
particles) the non-incremental form uses :meth:`FlowModel.project` as its projection.

What a scheme gives (:class:`solver.flow.schemes.TimeScheme`): ``implicit_weight`` θ,
``force_offset`` c, ``incremental`` and ``extrapolation_order``. What a frame gives: the model
of the step (where the operators come from, and when they are rebuilt), the old-configuration
terms and the convective term. A new scheme is its coefficients in the registry; a new frame
calls :func:`projection_step` (:class:`EulerianFrame`,
:class:`solver.flow.lagrangian.LagrangianFrame`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from solver.flow.model import FlowModel
from solver.flow.state import DivergedError, FlowState, StepInfo
from solver.linalg.block_cg import BlockJacobiCG

#: A velocity component's Helmholtz residual that is rounding, relative to the whole field's
#: right-hand side: such a component is solved whatever its own relative residual.
ROUNDING_FLOOR = 1e-14

if TYPE_CHECKING:  # annotations only: the registry builds on this module
    from solver.flow.schemes import TimeScheme


class Frame(Protocol):
    """Where a step's operators come from: fixed particles, or particles that move.

    ``body_force``, ``configuration_force`` (a force that depends on where the particles are, or
    None) and ``walls`` describe the forcing (:func:`solver.flow.integrate.unforced`);
    ``prepare`` readies the frame for a run; ``step`` takes one step of a registered scheme.
    """

    body_force: object
    configuration_force: object
    walls: object

    def prepare(self) -> None: ...

    def step(self, scheme: str, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]: ...


def extrapolate(current: np.ndarray, previous: np.ndarray | None, ratio: float, order: int) -> np.ndarray:
    """An explicit term at tⁿ⁺½ from its values at tⁿ and tⁿ⁻¹ (order 2, Adams–Bashforth) or tⁿ (order 1).

    ``ratio`` is Δt / Δtⁿ⁻¹; order 2 without a previous value (the first step) is order 1.
    """
    if order == 1 or previous is None:
        return current
    return (1.0 + 0.5 * ratio) * current - 0.5 * ratio * previous


def projection_step(
    scheme: TimeScheme,
    model: FlowModel,
    state: FlowState,
    dt: float,
    convection: np.ndarray | None = None,
    old_pressure_gradient: np.ndarray | None = None,
    old_viscous: np.ndarray | None = None,
) -> tuple[FlowState, StepInfo]:
    """One step of ``scheme`` projected on ``model`` (see the module docstring).

    Parameters
    ----------
    scheme
        The scheme's coefficients.
    model
        The operators of the configuration the step ends on.
    state
        (uⁿ, pⁿ) and what the scheme keeps (the last convective term, the last increment).
    dt
        Δt.
    convection
        (u·∇)u at tⁿ, or None where the particles carry it (no convective term).
    old_pressure_gradient, old_viscous
        ∇pⁿ and ∇²uⁿ on the configuration of uⁿ; None: that configuration is ``model``'s.

    Raises
    ------
    DivergedError
        A linear solve did not converge.
    """
    u, p, theta, nu = state.velocity, state.pressure, scheme.implicit_weight, model.viscosity
    incremental = scheme.incremental and model.projection == "consistent"
    explicit = model.force(state.time + scheme.force_offset * dt)
    if convection is not None:
        explicit = explicit - extrapolate(convection, state.convection, 1.0, scheme.extrapolation_order)
    if theta < 1.0:
        explicit = explicit + (1.0 - theta) * nu * (model.vector_laplacian(u) if old_viscous is None else old_viscous)
    if incremental:
        gradient = model.gradient(p)
        if old_pressure_gradient is not None and theta < 1.0:
            gradient = theta * gradient + (1.0 - theta) * old_pressure_gradient
        explicit = explicit - gradient
    intermediate, helmholtz = u + dt * explicit, 0
    if theta > 0.0:
        intermediate, helmholtz = solve_helmholtz(model, theta * dt * nu, intermediate, u, state.step)
    kept = convection if scheme.extrapolation_order > 1 else None
    time, step = state.time + dt, state.step + 1
    if not incremental and model.projection == "orthogonal":
        try:
            velocity, pressure, poisson = model.project(intermediate, dt)
        except DivergedError as error:
            raise DivergedError(state.step, error.reason) from None
        return FlowState(velocity, pressure, time, step, convection=kept), StepInfo(helmholtz, poisson)
    divergence = model.divergence(intermediate)
    if not incremental:
        pressure, poisson = solve_poisson(model, divergence / dt, p, state.step)
        velocity = intermediate - dt * model.gradient(pressure)
        return FlowState(velocity, pressure, time, step, convection=kept), StepInfo(helmholtz, poisson)
    guess = np.zeros_like(p) if state.increment is None else state.increment
    increment, poisson = solve_poisson(model, divergence / dt, guess, state.step)
    velocity = intermediate - dt * model.gradient(increment)
    pressure = p + increment - theta * nu * divergence
    return FlowState(velocity, pressure, time, step, convection=kept, increment=increment), StepInfo(helmholtz, poisson)


class EulerianFrame:
    """Fixed particles: one model, its operators and hierarchies built once, for every step.

    Parameters
    ----------
    model
        The flow problem.
    convection
        Whether the step has the convective term (u·∇)u (False: Stokes flow).
    """

    #: fixed particles: a force that depends on them is part of the model's body force
    configuration_force = None

    def __init__(self, model: FlowModel, convection: bool = True) -> None:
        self.model, self.convection = model, bool(convection)

    @property
    def body_force(self):
        return self.model.body_force

    @property
    def walls(self):
        return self.model.walls

    def prepare(self) -> None:
        """Forget the last run's increments: a model reused for a second run must not depend on the first."""
        self.model.forget_solutions()

    def step(self, scheme: str | TimeScheme, state: FlowState, dt: float) -> tuple[FlowState, StepInfo]:
        """One step of ``scheme`` (a registered name or scheme) on the model."""
        from solver.flow.schemes import TIME_SCHEMES

        coefficients = TIME_SCHEMES[scheme] if isinstance(scheme, str) else scheme
        convection = self.model.convection(state.velocity) if self.convection else None
        return projection_step(coefficients, self.model, state, dt, convection)


def solve_helmholtz(model: FlowModel, coefficient: float, rhs: np.ndarray, guess: np.ndarray, step: int) -> tuple[np.ndarray, int]:
    """(I - c ∇²) u = rhs, where ∇²u = L u + (the walls' affine part); the solution and its iterations.

    With ``model.mean_free_viscous`` ∇²u = L u - mean(L u) (no walls). Since L 1 = 0, the
    solution of (I - c(L - 11ᵀL/N)) u = rhs is that of (I - c L) u = rhs shifted by the
    constant that gives it the mean of rhs.
    """
    solver = model.helmholtz_solver(coefficient)
    rhs = rhs + coefficient * model.laplacian_wall_part
    if isinstance(solver, BlockJacobiCG):
        solution, info = solver.solve(rhs, guess)
        if not info.converged:
            raise DivergedError(step, f"Helmholtz solve did not converge (relative residual {info.residual:.1e})")
        iterations = info.iterations
    else:
        solution, iterations = np.empty_like(rhs), 0
        # each component to the velocity's scale: one that is zero up to rounding (w of a flow
        # in a plane, where a moved configuration's gradients leave 1e-17) is solved already
        field_tolerance = ROUNDING_FLOOR * float(np.linalg.norm(rhs))
        for axis in range(model.dim):
            solution[:, axis], info = solver.solve(rhs[:, axis], x0=guess[:, axis], atol=field_tolerance)
            iterations += info.iterations
            if not info.converged:
                raise DivergedError(step, f"Helmholtz solve did not converge (relative residual {info.residual:.1e})")
    if model.mean_free_viscous:
        solution += rhs.mean(axis=0) - solution.mean(axis=0)
    return solution, iterations


def solve_poisson(model: FlowModel, rhs: np.ndarray, guess: np.ndarray, step: int) -> tuple[np.ndarray, int]:
    """The pressure Poisson solve ∇²φ = rhs from ``guess``; the solution and its iterations."""
    solution, info = model.pressure_solver.solve(rhs, x0=guess)
    if not info.converged:
        raise DivergedError(step, f"pressure Poisson solve did not converge (relative residual {info.residual:.1e})")
    return solution, info.iterations
