"""Divergence clean-up: the smallest change of the velocity that removes what the projection left.

The consistent projection (:func:`solver.flow.stepping.projection_step`) solves the compact
pressure Laplacian L_p, not D G, and so leaves

    D uⁿ⁺¹ = Δt (L_p - D G) φ,

small where the particles form a lattice and φ is smooth. On moving particles it can be large
at single particles: next to a charged voxel surface (a 3D image with a double layer thinner
than a spacing) φ peaks at one particle of the first layer, G φ hardly changes the
divergence there, and the defect max|∇·u| h / max|u| stays at 0.2–0.8 for steps on end
while the flow elsewhere is fine (measured: ``python benchmarks/lagrangian_walls.py --images``).

:func:`remove_divergence` takes the velocity the projection gave and removes that divergence
with the smallest kinetic-energy change, δu = -V⁻¹ Dᵀψ with

    (D V⁻¹ Dᵀ) ψ = D u,

on the rows the frame measures (the rows next to a jump of the walls' velocity are left out,
as in :func:`solver.flow.lagrangian.incompressibility_defect`), by conjugate gradients with a
Jacobi preconditioner from ψ = 0, matrix-free (a product with D and one with Dᵀ per
iteration). The CG residual is the divergence of the cleaned velocity itself, so the
iteration stops as soon as the largest one is below ``target`` (times max|u| / h of the
velocity it was given), and does nothing where the projection already met it. Each iterate from ψ = 0 has
½ ψᵀAψ - ψᵀ D u ≤ 0, which is half of Σ V |u - V⁻¹Dᵀψ|² - Σ V |u|²: the clean-up never adds
kinetic energy, at any number of iterations. The pressure is left as the projection gave it:
the change is a velocity correction of the size of the defect, not a pressure gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.flow.model import FlowModel

#: Largest max|∇·u| h / max|u| the clean-up leaves (it stops once below): two fifths of the
#: frame's disorder limit. Measured on the charged 3D image of ``python
#: benchmarks/lagrangian_walls.py --images --targets 0.05 0.1 0.15``: 724, 278 and 172
#: CG iterations over the 150 steps, electro-osmotic flow rate 5.3, 4.4 and 3.9 % below fixed
#: particles at the same h, closest particles 0.35, 0.33 and 0.27 spacings apart.
CLEANUP_TARGET = 0.1
#: Most CG iterations of one clean-up.
CLEANUP_ITERATIONS = 50


@dataclass
class CleanupInfo:
    """What one :func:`remove_divergence` did: CG ``iterations``, the defect ``before`` and ``after`` (max|∇·u| h / max|u|, each over its own velocity)."""

    iterations: int
    before: float
    after: float


def remove_divergence(
    model: FlowModel,
    velocity: np.ndarray,
    volume: np.ndarray,
    rows: np.ndarray | None = None,
    target: float = CLEANUP_TARGET,
    max_iterations: int = CLEANUP_ITERATIONS,
) -> tuple[np.ndarray, CleanupInfo]:
    """``velocity`` (n_fluid, dim) less V⁻¹Dᵀψ, with the divergence on ``rows`` brought below ``target`` (see the module docstring).

    ``volume`` (n_fluid,) the fluid particles' volumes; ``rows`` (n_fluid,) bool, the rows
    measured and cleaned (None: all). Returns the new velocity (a copy) and the work done.
    """
    velocity = np.array(velocity, dtype=np.float64, copy=True)
    n, dim = velocity.shape
    speed = float(np.sqrt((velocity**2).sum(axis=1)).max())
    if speed == 0.0 or max_iterations <= 0:
        return velocity, CleanupInfo(0, 0.0, 0.0)
    divergence = model.divergence_matrix
    if rows is not None:
        divergence = divergence[np.flatnonzero(rows)]
    inverse_volume = np.tile(1.0 / np.asarray(volume, dtype=np.float64), dim)
    scale = model.h / speed
    # the residual r = D u - A ψ is the divergence of u - V⁻¹Dᵀψ (the walls' affine part of the
    # divergence, a moving wall's, included through model.divergence)
    full = model.divergence(velocity)
    residual = full if rows is None else full[rows]
    before = float(np.abs(residual).max()) * scale if residual.size else 0.0
    if before <= target:
        return velocity, CleanupInfo(0, before, before)
    # Jacobi: the diagonal of D V⁻¹ Dᵀ, each row's squared entries over the volumes
    squared = divergence.multiply(divergence).tocsr()
    diagonal = squared @ inverse_volume
    diagonal[diagonal <= 0] = 1.0
    psi = np.zeros(divergence.shape[0])
    preconditioned = residual / diagonal
    direction = preconditioned.copy()
    rho = float(residual @ preconditioned)
    after, iterations = before, 0
    while iterations < max_iterations and after > target and rho > 0:
        product = divergence @ (inverse_volume * (divergence.T @ direction))
        curvature = float(direction @ product)
        if not curvature > 0:
            break
        step = rho / curvature
        psi += step * direction
        residual = residual - step * product
        iterations += 1
        after = float(np.abs(residual).max()) * scale
        preconditioned = residual / diagonal
        rho, previous = float(residual @ preconditioned), rho
        direction = preconditioned + (rho / previous) * direction
    cleaned = velocity - (inverse_volume * (divergence.T @ psi)).reshape(dim, n).T
    # the defect as the frame reads it: over the cleaned velocity's own largest speed
    cleaned_speed = float(np.sqrt((cleaned**2).sum(axis=1)).max())
    after = float(np.abs(residual).max()) * model.h / cleaned_speed if cleaned_speed > 0 else 0.0
    return cleaned, CleanupInfo(iterations, before, after)
