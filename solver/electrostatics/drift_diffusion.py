"""Scharfetter–Gummel pair fluxes of a species that diffuses and drifts in a potential.

A species of valence z (concentration n in units of the bulk, lengths and ψ as in
:mod:`solver.electrostatics.poisson_boltzmann`, time in units of L²/D) obeys

    ∂n/∂t = -∇·J,   J = -(∇n + z n ∇ψ).

Between two particles i and j the exact flux of this 1-D problem along the segment, with ψ
linear between them (Scharfetter & Gummel 1969), is

    F_ij = G_ij [B(-Δ_ij) n_j - B(Δ_ij) n_i],   Δ_ij = z (ψ_j - ψ_i),   B(x) = x / (eˣ - 1),

F_ij the rate at which i gains from j, G_ij = G_ji ≥ 0 a pair conductance. Three properties
make it the flux of choice here:

- it is antisymmetric, F_ji = -F_ij, so Σ_i V_i n_i changes only through boundary fluxes
  (conservation to round-off);
- it vanishes exactly for the Boltzmann distribution n_j / n_i = e^{-Δ_ij}, since
  B(-x) = eˣ B(x): at zero current the discrete steady state is n = e^{-zψ} particle by
  particle, and Poisson–Nernst–Planck reduces to the discrete Poisson–Boltzmann equation;
- both coefficients are positive, so the matrix of a step is an M-matrix and n stays
  positive, at any |Δ| (potentials to 40 kT/e across a few particles included).

These functions act elementwise on arrays of pairs.
"""

from __future__ import annotations

import numpy as np

#: Below this |x| the Bernoulli function and its derivative use their Taylor series, where
#: x / expm1(x) would lose digits to cancellation in the derivative.
_SERIES_BELOW = 1e-4


def bernoulli(x: np.ndarray) -> np.ndarray:
    """B(x) = x / (eˣ - 1), B(0) = 1, without overflow for large |x|."""
    x = np.asarray(x, dtype=np.float64)
    small = np.abs(x) < _SERIES_BELOW
    safe = np.where(small, 1.0, x)
    with np.errstate(over="ignore"):
        value = safe / np.expm1(safe)  # x → +∞: x e^{-x} → 0; x → -∞: expm1 → -1, B → -x
    return np.where(small, 1.0 - 0.5 * x + x * x / 12.0, value)


def bernoulli_derivative(x: np.ndarray) -> np.ndarray:
    """B'(x) = (B(x)(1 - B(x)) - x B(x)) / x, B'(0) = -1/2."""
    x = np.asarray(x, dtype=np.float64)
    small = np.abs(x) < _SERIES_BELOW
    safe = np.where(small, 1.0, x)
    b = bernoulli(safe)
    return np.where(small, -0.5 + x / 6.0, (b * (1.0 - b) - safe * b) / safe)


def pair_flux(conductance: np.ndarray, n_i: np.ndarray, n_j: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """F_ij = G_ij [B(-Δ) n_j - B(Δ) n_i]: what particle i gains from j."""
    return conductance * (bernoulli(-delta) * n_j - bernoulli(delta) * n_i)


def pair_flux_derivatives(conductance: np.ndarray, n_i: np.ndarray, n_j: np.ndarray, delta: np.ndarray):
    """(∂F/∂n_i, ∂F/∂n_j, ∂F/∂Δ) of :func:`pair_flux`."""
    plus, minus = bernoulli(delta), bernoulli(-delta)
    d_delta = conductance * (-bernoulli_derivative(-delta) * n_j - bernoulli_derivative(delta) * n_i)
    return -conductance * plus, conductance * minus, d_delta
