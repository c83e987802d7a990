"""Steady Stokes flow solved as steady: Krylov on the fixed point of the implicit time step.

The incremental projection step Φ of ``implicit1`` (:func:`solver.flow.stepping.projection_step`) has
the exact discrete steady state as its fixed point: x = Φ(x), x = (u, p), holds exactly
when ∇·u = 0 and -∇p + ν∇²u + f - (u·∇)u = 0 on the particles, for every Δt. Marching
x ← Φ(x) converges to it like a Richardson iteration whose slowest modes (the projection's,
past corners and in the narrow throats of a porous medium) decay slowly; GMRES on

    F(x) = Φ(x) - x = 0

removes them in a few tens of steps. With a large Δt the backward-Euler step is a Stokes
preconditioner (Tuckerman 1989; Tuckerman & Barkley 2000, "Bifurcation analysis for
timesteppers"): Φ(x) - x ≈ -(Stokes operator)⁻¹ (steady residual), so the Krylov iterations do
not grow with resolution the way time steps do.

The solve is of Stokes flow: the step runs without its (explicit) convection term, so that F
is affine, x ↦ J x + F(0), and J v = F(x + v) - F(x) holds for a v of any size (a step as large
as the state keeps the difference far above the rounding of the linear solves inside Φ).
With convection F is quadratic in u, and finite differences of large Krylov vectors measure
the quadratic term instead of J (measured: a 12 % change of J v between steps of size 1 and 2).
Each outer iteration solves J δ = -F(x) by restarted GMRES, every product one time step; a
second outer iteration only mops up the inexactness of the inner solves. The run stops once both steady residuals (:func:`steady_residual`: momentum, Stokes without
convection, and continuity) are below ``rtol``: the residual
of the steady equations, not a final time.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.sparse.linalg as spla

from solver.flow.integrate import RunStatistics
from solver.flow.model import FlowModel
from solver.flow.schemes import TIME_SCHEMES
from solver.flow.state import DivergedError, FlowState

#: Krylov vectors kept between restarts of the inner GMRES (each a state: (dim + 1) N numbers),
#: fewer where they would take more than :data:`KRYLOV_BYTES`.
RESTART = 200
KRYLOV_BYTES = 1 << 30
#: A restart cycle that leaves more than this fraction of the residual it started from has
#: stagnated: GMRES starts again from its iterate with twice the restart, up to what
#: :data:`KRYLOV_BYTES` allows, and keeps that restart for the rest of the solve.
STAGNATION = 0.5
#: The pressure block's weight over the first step's ratio of velocity to pressure change.
PRESSURE_WEIGHT = 0.1
#: The smallest relative tolerance asked of the inner GMRES: below it the rounding of the
#: linear solves inside each step (Poisson 1e-7) is all that is left to reduce.
MIN_FORCING = 1e-8
#: The inner solve's relative tolerance is at most this (a forcing term, Eisenstat–Walker style).
MAX_FORCING = 0.1


def steady_residual(model: FlowModel, state: FlowState, stokes: bool = False) -> float:
    """The larger of :func:`momentum_residual` and :func:`divergence_residual`: both steady equations."""
    return max(momentum_residual(model, state, stokes), divergence_residual(model, state))


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def divergence_residual(model: FlowModel, state: FlowState) -> float:
    """rms(∇·u - mean) h / rms(u): the continuity residual on the scale of the kernel (0 for u ≡ 0).

    The mean (of each fluid region) is left out: next to walls the discrete divergence of a
    periodic field does not sum to zero, and that constant is the part the singular pressure
    solve removes along its null space instead of projecting it (li_air_pore, nx 32: with it
    the residual stalled at 4e-5). Root-mean-square norms, as the largest value sits on one
    particle next to a curved surface.
    """
    speed = _rms(state.velocity)
    divergence = model.divergence(state.velocity)
    regions = model.pressure_regions
    divergence = divergence - (np.bincount(regions, divergence) / np.maximum(np.bincount(regions), 1))[regions]
    size = _rms(divergence) * model.h
    return size / speed if speed > 0 else (0.0 if size == 0 else np.inf)


def momentum_residual(model: FlowModel, state: FlowState, stokes: bool = False) -> float:
    """rms(-∇p + ν∇²u + f - (u·∇)u) over rms(f) (or rms(ν∇²u) without a force): the steady momentum residual.

    ``stokes``: without the convection term.
    """
    force = model.force(state.time)
    viscous = model.viscosity * model.vector_laplacian(state.velocity)
    residual = -model.gradient(state.pressure) + viscous + force
    if not stokes:
        residual -= model.convection(state.velocity)
    scale = max(_rms(force), _rms(viscous))
    size = _rms(residual)
    return size / scale if scale > 0 else (0.0 if size == 0 else np.inf)


def solve_steady(
    model: FlowModel, state: FlowState, dt: float, rtol: float, max_steps: int = 2000, progress: Callable[[float], None] | None = None
) -> tuple[FlowState, RunStatistics]:
    """The steady state of ``model`` from the guess ``state``, to the steady criterion ``rtol``.

    Parameters
    ----------
    model
        The flow problem (fixed particles; its body force must not depend on time).
    state
        Initial guess (rest, or an earlier solution).
    dt
        Step of the fixed-point map; large steps precondition best.
    rtol
        Stop once :func:`steady_residual` ≤ rtol.
    max_steps
        Most time steps (products) to spend; past them the run is ``failed`` with the
        residual reached.
    progress
        Called with the fraction of ``max_steps`` spent now and then, and 1 at the end.

    Returns
    -------
    state, statistics
        The last state Φ(x) (``time`` counts the steps times Δt) and the work: ``n_steps`` the
        time steps taken, ``steady`` whether ``rtol`` was met.
    """
    stepper = TIME_SCHEMES["implicit1"]
    n, dim = model.n_fluid, model.dim
    statistics = RunStatistics(step_size=dt)
    model.forget_solutions()

    weight = 1.0  # of the pressure block in x, set from the first step below

    def unpack(x: np.ndarray) -> FlowState:
        return FlowState(x[: n * dim].reshape(n, dim).copy(), x[n * dim :] / weight)

    regions = model.pressure_regions
    counts = np.maximum(np.bincount(regions), 1)

    def pack(flow: FlowState) -> np.ndarray:
        # the pressure's constant (one per region) is not part of the steady state: where the
        # discrete divergence does not sum to zero the step shifts it every time, a drift that
        # F would carry and GMRES could never remove (measured: a stall at 3e-5)
        pressure = flow.pressure - (np.bincount(regions, flow.pressure) / counts)[regions]
        return np.concatenate([flow.velocity.ravel(), weight * pressure])

    def step(x: np.ndarray, last: bool = False) -> tuple[FlowState, np.ndarray]:
        """Φ(x); ``last``: the step that evaluates the final iterate, past the budget."""
        if statistics.n_steps >= max_steps and not last:
            raise _OutOfSteps
        new, info = stepper.step(model, unpack(x), dt, convection=False)
        statistics.n_steps += 1
        if progress is not None and statistics.n_steps % 10 == 0:
            progress(statistics.n_steps / max_steps)
        statistics.helmholtz_iterations += info.helmholtz_iterations
        statistics.poisson_iterations += info.poisson_iterations
        return new, pack(new)

    try:
        first, _ = stepper.step(model, state, dt, convection=False)
        statistics.n_steps += 1
        # GMRES minimises one norm over both blocks: the pressure is weighed down to a tenth of
        # the first step's ratio of velocity to pressure change, at most 1 (sc spheres, nx 24,
        # to a velocity-change criterion: 156 steps with weight 1, 47 with 0.01, 0.005-0.05 alike;
        # without the cap a flow with no pressure at all weighed its rounding by 1e10)
        change_u = float(np.linalg.norm(first.velocity - state.velocity))
        change_p = float(np.linalg.norm(first.pressure - first.pressure.mean() - state.pressure + state.pressure.mean()))
        weight = min(1.0, PRESSURE_WEIGHT * change_u / change_p) if change_p > 0 else 1.0
        x = pack(first)
        new, image = step(x)
        residual = image - x
        reached = steady_residual(model, new, stokes=True)
        largest_restart = int(max(20, KRYLOV_BYTES // (8 * x.size)))
        restart = int(min(RESTART, largest_restart))
        while reached > rtol:
            base, base_residual = x, residual
            # F is affine (Stokes): a step as large as the state (or, from rest, as the residual)
            # keeps the difference far above the rounding of the solves
            scale = max(float(np.linalg.norm(base)), float(np.linalg.norm(base_residual)))

            last_product: list[np.ndarray | None] = [None, None]  # J's last input and output

            def jacobian(v: np.ndarray) -> np.ndarray:
                norm = float(np.linalg.norm(v))
                if norm == 0.0:
                    return np.zeros_like(v)
                size = scale / norm
                product = (step(base + size * v)[1] - (base + size * v) - base_residual) / size
                last_product[0], last_product[1] = np.array(v).ravel(), product
                return product

            forcing = max(MIN_FORCING, min(MAX_FORCING, 0.5 * rtol / reached))
            operator = spla.LinearOperator((x.size, x.size), matvec=jacobian, dtype=np.float64)
            latest = [np.zeros_like(x)]  # the iterate after each restart: kept if the budget runs out
            cycle_start = [float(np.linalg.norm(base_residual))]

            def after_cycle(iterate: np.ndarray) -> None:
                latest[0] = np.array(iterate)
                # scipy's last product before this call is J at the iterate (its true residual),
                # so the cycle's progress costs no step
                if last_product[0] is None or not np.array_equal(last_product[0], latest[0]):
                    return
                left = float(np.linalg.norm(-base_residual - last_product[1]))
                if left > STAGNATION * cycle_start[0] and restart < largest_restart:
                    raise _Stagnated
                cycle_start[0] = left

            try:
                correction, _ = spla.gmres(
                    operator, -base_residual, rtol=forcing, atol=0.0, restart=restart, maxiter=max_steps,
                    callback=after_cycle, callback_type="x",
                )
            except _OutOfSteps:
                x = base + latest[0]
                new, _ = step(x, last=True)
                raise
            except _Stagnated:
                # from the stagnated cycle's iterate, with room for a longer Krylov space
                correction = latest[0]
                restart = min(2 * restart, largest_restart)
            x = base + correction
            new, image = step(x)
            residual = image - x
            reached = steady_residual(model, new, stokes=True)
            if not np.isfinite(reached):
                raise DivergedError(statistics.n_steps, "steady solve produced a non-finite state")
    except _OutOfSteps:
        reached = steady_residual(model, new, stokes=True)
        if not reached <= rtol:
            statistics.steady_residual = reached
            statistics.status, statistics.reason = "failed", f"steady solve: residual {reached:.1e} > {rtol:.1e} after {max_steps} steps"
            return new, statistics
        # the last GMRES iterate, evaluated past the budget, meets the criterion: the answer
    except DivergedError as error:
        statistics.status, statistics.reason, statistics.failed_step = "diverged", error.reason, error.step
        return unpack(x), statistics
    if progress is not None:
        progress(1.0)
    statistics.steady = True
    statistics.steady_residual = reached
    return FlowState(new.velocity, new.pressure, statistics.n_steps * dt, statistics.n_steps), statistics


class _OutOfSteps(Exception):
    """The step budget of a steady solve is spent."""


class _Stagnated(Exception):
    """A restart cycle of the inner GMRES kept more than :data:`STAGNATION` of its residual."""
