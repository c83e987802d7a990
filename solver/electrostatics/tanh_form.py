"""Poisson–Boltzmann in the variable w = tanh(ψ/4), in which a thin double layer is smooth.

With ψ = 4 artanh w, ψ' = 4/(1 - w²), ψ'' = 8w/(1 - w²)², the equation ∇²ψ = κ² f(ψ)
divided by ψ'(w) reads

    ∇²w + c(w) |∇w|² = κ² q(w),   c(w) = 2w/(1 - w²),   q(w) = f(4 artanh w)(1 - w²)/4

(nonlinear f = sinh: q = w(1 + w²)/(1 - w²)). The Gouy–Chapman profile is
w = tanh(ζ/4) e^{-κx}: smooth on the Debye length whatever ζ, whereas ψ falls from 40 to 7
within κx = 0.05 at ζ = 40. The charged surfaces' Dirichlet value is w = tanh(ζ/4) with the
same Morris/Holmes extrapolation as for ψ (:mod:`solver.electrostatics.boundaries`), now of a
smooth field; insulating surfaces copy w of their mirror, and periodic axes come with the
stencil. ∇w uses the stencil's gradient weights with the same boundary values, so the
discretisation is the potential form's Laplacian plus one gradient term. The Jacobian

    J = L + diag(c'(w)|g|²) + 2 diag(c(w)) Σ_a diag(g_a) G_a - κ² diag(q'(w)),   g = ∇w,

with c' = 2(1 + w²)/(1 - w²)² and q' = f'(ψ) - f(ψ) w/2, is not symmetric.

Measured (``tests/solver/test_tanh_form.py``, Gouy–Chapman κ 10): at ζ = 40 the maximum
error over κx ≥ 0.3 falls at second order from nx 50 to 200, where the potential form is
first order (the unresolved layer acting as a wall shifted by about 0.55 dx).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solver.electrostatics.models import PBModel
from solver.operators.assembly import pair_matrix


@dataclass(frozen=True)
class BoundaryPairs:
    """The electrolyte rows' pairs by kind, in unknown numbers, as the PB assembly sorts them.

    ``inner``: (rows, columns, pair index) between electrolyte particles; ``mirrored``: pairs
    with insulating particles, columns their mirrors; ``charged``: (rows, pair index, β_ij,
    ζ_j) with charged boundary particles.
    """

    n: int
    inner: tuple[np.ndarray, np.ndarray, np.ndarray]
    mirrored: tuple[np.ndarray, np.ndarray, np.ndarray]
    charged: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def gradient_operators(pairs: BoundaryPairs, gradient_weights: np.ndarray) -> tuple[list[sp.csr_matrix], np.ndarray]:
    """G_a and the constant part g_a with ∇_a w = G_a w + g_a, charged pairs extrapolated to tanh(ζ/4).

    Returns
    -------
    matrices, constant
        dim CSR matrices (n, n) and the (n, dim) constant part.
    """
    n = pairs.n
    (i_in, j_in, k_in), (i_mi, j_mi, k_mi), (i_ch, k_ch, beta, zeta) = pairs.inner, pairs.mirrored, pairs.charged
    dim = gradient_weights.shape[1]
    matrices, constant = [], np.zeros((n, dim))
    target = np.tanh(0.25 * zeta)
    for axis in range(dim):
        weight = gradient_weights[:, axis]
        scaled = weight[k_ch] * beta
        diagonal = -np.bincount(i_in, weight[k_in], minlength=n) - np.bincount(i_mi, weight[k_mi], minlength=n) - np.bincount(i_ch, scaled, minlength=n)
        matrices.append(pair_matrix(np.concatenate([i_in, i_mi]), np.concatenate([j_in, j_mi]), np.concatenate([weight[k_in], weight[k_mi]]), diagonal, n))
        constant[:, axis] = np.bincount(i_ch, scaled * target, minlength=n)
    return matrices, constant


def potential(w: np.ndarray) -> np.ndarray:
    """ψ = 4 artanh w."""
    return 4.0 * np.arctanh(w)


def source(model: PBModel, w: np.ndarray) -> np.ndarray:
    """q(w) = f(ψ)(1 - w²)/4."""
    return model.f(potential(w)) * (1.0 - w * w) * 0.25


def source_derivative(model: PBModel, w: np.ndarray) -> np.ndarray:
    """q'(w) = f'(ψ) - f(ψ) w / 2."""
    psi = potential(w)
    return model.df(psi) - 0.5 * model.f(psi) * w


class TanhForm:
    """Residual and Jacobian of PB in w = tanh(ψ/4) on the potential form's matrices.

    Parameters
    ----------
    laplacian
        The electrolyte Laplacian with the boundary pairs folded in (the potential form's L).
    boundary_part
        Σ_charged a_ij β_ij tanh(ζ_j/4): the constant part of ∇²w.
    gradients, gradient_part
        :func:`gradient_operators`.
    kappa, model
        κ and the charge model.
    """

    def __init__(
        self, laplacian: sp.csr_matrix, boundary_part: np.ndarray, gradients: list[sp.csr_matrix], gradient_part: np.ndarray, kappa: float, model: PBModel
    ) -> None:
        self.laplacian, self.boundary_part = laplacian, boundary_part
        self.gradients, self.gradient_part = gradients, gradient_part
        self.kappa2, self.model = kappa * kappa, model
        self.boundary_norm = float(np.linalg.norm(boundary_part))

    def gradient(self, w: np.ndarray) -> np.ndarray:
        """∇w, (n, dim)."""
        return np.stack([matrix @ w for matrix in self.gradients], axis=1) + self.gradient_part

    def residual(self, w: np.ndarray) -> np.ndarray:
        """F(w) = ∇²w + c(w)|∇w|² - κ² q(w)."""
        g = self.gradient(w)
        c = 2.0 * w / (1.0 - w * w)
        return self.laplacian @ w + self.boundary_part + c * (g * g).sum(axis=1) - self.kappa2 * source(self.model, w)

    def jacobian(self, w: np.ndarray) -> sp.csr_matrix:
        """∂F/∂w (see the module docstring)."""
        g = self.gradient(w)
        one_minus = 1.0 - w * w
        c = 2.0 * w / one_minus
        dc = 2.0 * (1.0 + w * w) / (one_minus * one_minus)
        matrix = self.laplacian + sp.diags(dc * (g * g).sum(axis=1) - self.kappa2 * source_derivative(self.model, w))
        for axis, gradient in enumerate(self.gradients):
            matrix = matrix + sp.diags(2.0 * c * g[:, axis]) @ gradient
        return matrix.tocsr()

    def scale(self, w: np.ndarray) -> float:
        """s = ‖b‖ + κ²‖q(w)‖, the size of the terms that balance."""
        return self.boundary_norm + self.kappa2 * float(np.linalg.norm(source(self.model, w)))
