"""Steady diffusion into a slit with reactive walls against the Robin eigenvalue across it.

In the slit 0 < y < 1 with -(1/Pe) ∂c/∂n = Da c on both walls, ∇²c = 0 has the separable
modes c = cos(λ(y - ½)) e^{-λx}, λ the first root of λ tan(λ/2) = Pe Da (the Robin
eigenvalue; Carslaw & Jaeger 1959, §3.10; the Graetz–Lévêque problem without flow). The ends
x = 0 and x = 2 are fixed-concentration boundaries carrying that mode, so it is the exact
solution; the walls are the solver's reactive boundaries (ghost μ_j c_mirror,
:mod:`solver.transport.pairs`). Pe = 1.

The discrete decay rate λ_h is read off the column sums S_k of the steady solution (one
linear solve): far from the ends S_k = a e^{-λ_h x_k} + b e^{λ_h x_k} (the higher symmetric
modes decay at least as e^{-2πx}), so S_{k-1} + S_{k+1} = 2 cosh(λ_h dx) S_k exactly, fitted
by least squares over the middle half of the slit.

Measured (relative decay-rate error for 10, 20, 40 particles across): Da 0.1: 1.5e-4, 3.8e-5,
9.6e-6; Da 1: 1.1e-3, 2.8e-4, 7.2e-5; Da 10: 1.6e-3, 4.1e-4, 1.1e-4 (order 2.0, 1.9, 1.9);
the relative L2 error of c against the mode: 1.8e-4, 4.6e-5, 1.2e-5 (Da 0.1), 5.0e-3, 1.4e-3,
3.8e-4 (Da 10). The first version's ghost (linear through c_s = c_i / (1 + Pe Da d_i))
converged at first order in L2 (1.2e-3, 4.6e-4, 2.1e-4 at Da 0.1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.transport import FIXED, REACTIVE, TransportModel, box_boundaries

PECLET = 1.0
LENGTH = 2.0
RESOLUTIONS = (10, 20, 40)


def robin_eigenvalue(peclet_damkohler: float) -> float:
    """First root of λ tan(λ/2) = Pe Da in (0, π)."""
    return brentq(lambda lam: lam * math.tan(lam / 2.0) - peclet_damkohler, 1e-12, math.pi - 1e-12)


def slit_solution(n: int, damkohler: float, h_per_dx: float = 1.3):
    """Steady c on the lattice of n particles across, its particles, spacing, λ, the mode there, and the model."""
    kernel = KERNELS["wendland_c2"]
    dx = 1.0 / n
    lattice = walled_lattice((round(LENGTH * n), n), dx, (True, True), wall_layers(kernel.support * h_per_dx))
    lam = robin_eigenvalue(PECLET * damkohler)

    def mode(points: np.ndarray) -> np.ndarray:
        return np.cos(lam * (points[:, 1] - 0.5)) * np.exp(-lam * points[:, 0])

    faces = {(0, -1): FIXED, (0, 1): FIXED, (1, -1): REACTIVE, (1, 1): REACTIVE}
    boundaries = box_boundaries(lattice.points, np.zeros(2), np.array([LENGTH, 1.0]), faces, mirror=lattice.mirror, value=mode, damkohler=damkohler)
    stencil = Stencil.build(lattice.points, np.full(lattice.points.shape[0], dx * dx), lattice.box, h_per_dx * dx, kernel)
    model = TransportModel(stencil, boundaries, PECLET)
    points = lattice.points[boundaries.fluid]
    return model.steady(), points, dx, lam, mode(points), model


def decay_rate(c: np.ndarray, points: np.ndarray, dx: float) -> float:
    """λ_h from S_{k-1} + S_{k+1} = 2 cosh(λ_h dx) S_k over the middle half."""
    column = np.floor(points[:, 0] / dx).astype(np.int64)
    sums = np.bincount(column, c)
    x = (np.arange(sums.shape[0]) + 0.5) * dx
    k = np.flatnonzero((x > 0.25 * LENGTH) & (x < 0.75 * LENGTH))
    ratio = np.dot(sums[k - 1] + sums[k + 1], sums[k]) / (2.0 * np.dot(sums[k], sums[k]))
    return float(np.arccosh(ratio) / dx)


def fitted_order(errors: list[float]) -> float:
    return float(-np.polyfit(np.log(RESOLUTIONS), np.log(errors), 1)[0])


@pytest.mark.parametrize("damkohler", [0.1, 1.0, 10.0])
def test_the_decay_rate_into_a_reactive_slit_converges_at_second_order(damkohler: float) -> None:
    rate_errors, l2_errors = [], []
    for n in RESOLUTIONS:
        c, points, dx, lam, exact, _ = slit_solution(n, damkohler)
        rate_errors.append(abs(decay_rate(c, points, dx) - lam) / lam)
        l2_errors.append(float(np.linalg.norm(c - exact) / np.linalg.norm(exact)))
    assert rate_errors[-1] < 2e-4, rate_errors
    assert fitted_order(rate_errors) > 1.8, rate_errors
    assert fitted_order(l2_errors) > 1.8, l2_errors


def test_reactive_walls_take_up_what_the_reservoir_supplies_at_steady_state() -> None:
    """At steady state the inflow through the ends equals the consumption at the walls."""
    c, _, _, _, _, model = slit_solution(20, 1.0)
    fluxes = model.boundary_fluxes(c)
    assert fluxes.consumption > 0.1
    assert abs(fluxes.net) <= 1e-9 * fluxes.consumption
