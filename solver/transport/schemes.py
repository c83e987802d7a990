"""θ-schemes for the transport equation, registered by name; the step is written once.

| name | θ | order |
| backward_euler | 1 | 1 |
| crank_nicolson | ½ | 2 |

With R(c) = K c + s (:class:`~solver.transport.model.TransportModel`), one step solves

    (V/Δt - θK) c* = V cⁿ/Δt + (1 - θ) R(cⁿ) + θ s

and then updates in flux form,

    cⁿ⁺¹ = cⁿ + Δt V⁻¹ [θ R(c*) + (1 - θ) R(cⁿ)],

which equals c* up to the solve's residual (cⁿ⁺¹ - c* = Δt V⁻¹ (b - M c*)) but makes
Σ V cⁿ⁺¹ - Σ V cⁿ = Δt [θ B(c*) + (1 - θ) B(cⁿ)] hold to round-off whatever the solver's
tolerance: the antisymmetric pair fluxes in R cancel in the sum, and B (the boundary fluxes)
is what the step reports. Backward Euler damps pure advection (numerical diffusion about
Δt |u|²/2); Crank–Nicolson does not (Crank & Nicolson 1947). Where cross-stream diffusion is
fast, as in Taylor dispersion, what is left is the slow mode, whose rate both resolve: on
``slit_dispersion`` (Pe 30, Δt 0.05) the two schemes' dispersion coefficients agree to 2e-6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.registry import Registry
from solver.transport.model import BoundaryFluxes, TransportModel


@dataclass(frozen=True)
class ThetaScheme:
    """A one-step θ-scheme: the implicit weight θ and the order it reaches."""

    name: str
    theta: float
    order: int


TRANSPORT_SCHEMES: Registry[ThetaScheme] = Registry("transport time scheme")
for _scheme in (ThetaScheme("backward_euler", 1.0, 1), ThetaScheme("crank_nicolson", 0.5, 2)):
    TRANSPORT_SCHEMES.add(_scheme.name, _scheme)


@dataclass(frozen=True)
class TransportStep:
    """What one step did.

    Attributes
    ----------
    fluxes
        ∫ over the step of the boundary fluxes (inflow, consumption), θ-weighted as the step.
    iterations
        Krylov iterations of the solve.
    residual
        Relative residual of the solve.
    consumed
        (n_fluid,) ∫ over the step of each particle's consumption at reactive surfaces,
        θ-weighted as the step (its sum is ``fluxes.consumption``).
    """

    fluxes: BoundaryFluxes
    iterations: int
    residual: float
    consumed: np.ndarray | None = None


def step(model: TransportModel, c: np.ndarray, dt: float, scheme: str | ThetaScheme) -> tuple[np.ndarray, TransportStep]:
    """Advance c (n_fluid,) by Δt with ``scheme``; returns cⁿ⁺¹ and the step's boundary fluxes."""
    scheme = TRANSPORT_SCHEMES[scheme] if isinstance(scheme, str) else scheme
    theta, volume = scheme.theta, model.volume
    explicit = theta < 1.0  # backward Euler weighs the old level's terms by 0: they are not formed
    rate = model.rate(c) if explicit else None
    rhs = volume * c / dt + theta * model.source
    if explicit:
        rhs += (1.0 - theta) * rate
    solution, info = model.step_solver(theta, dt).solve(rhs, x0=c)
    if not info.converged:
        raise RuntimeError(f"transport step did not converge (relative residual {info.residual:.1e})")
    implicit_rate = model.rate(solution)
    after, consumed = model.boundary_fluxes(solution), model.consumption(solution)
    if explicit:
        updated = c + dt * (theta * implicit_rate + (1.0 - theta) * rate) / volume
        before = model.boundary_fluxes(c)
        fluxes = BoundaryFluxes(
            dt * (theta * after.inflow + (1.0 - theta) * before.inflow),
            dt * (theta * after.consumption + (1.0 - theta) * before.consumption),
        )
        consumed = dt * (theta * consumed + (1.0 - theta) * model.consumption(c))
    else:
        updated = c + dt * implicit_rate / volume
        fluxes = BoundaryFluxes(dt * after.inflow, dt * after.consumption)
        consumed = dt * consumed
    return updated, TransportStep(fluxes, info.iterations, info.residual, consumed)
