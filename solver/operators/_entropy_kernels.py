"""Compiled positive Laplacian rows, exact for quadratics, of maximum entropy.

A row ∇²f_i = Σ_j w_j (f_j - f_i) with every w_j ≥ 0 puts the row's Gershgorin disc, centre
-Σ_j w_j and radius Σ_j w_j, in the closed left half-plane; a Laplacian made of such rows has
no eigenvalue with positive real part, so no implicit step can grow a mode of its own. Among
the positive weights that are exact for quadratics,

    Σ_j w_j (x_j - x_i) = 0,    Σ_j w_j (x_j - x_i)⊗(x_j - x_i) = 2 I,

the row takes those closest to the standard SPH weights p_j = -2 V_j (x_ij·∇W_ij) / r_ij² in
relative entropy, Σ_j w_j log(w_j / p_j) - w_j (the local maximum-entropy form of Arroyo &
Ortiz 2006, Int. J. Numer. Meth. Engng 65, 2167, with the Laplacian's moments instead of the
interpolant's). The minimiser is w_j = p_j exp(λ·m_j), m_j the linear and quadratic monomials
of x_j - x_i, with λ the minimiser of the convex dual F(λ) = Σ_j p_j exp(λ·m_j) - λ·t, found
by Newton's method. When the moments cannot be met with positive weights (fewer neighbours
than moments, or all on one side) the dual has no minimum and the iteration is abandoned.

``_corrected_kernels.corrected_weights`` compiles these functions into itself, and numba's
on-disk cache checks only the caller's own source file: after editing this file, delete the
cached ``corrected_weights`` (``solver/operators/__pycache__/_corrected_kernels.corrected_weights*``).
"""

from __future__ import annotations

import numpy as np

from solver._jit import jit
from solver.operators._small_matrix import invert_small

#: Newton iterations before a row is declared infeasible
MAX_ITERATIONS = 50
#: largest moment residual, in units of the target 2 I, of an accepted row
TOLERANCE = 1e-12
#: multipliers beyond this size mean the weights are running off to a recession direction
DIVERGED = 1e4
_EXPONENT_CAP = 700.0


@jit
def _monomials(dx: np.ndarray, k: int, scale: float, dim: int, out: np.ndarray) -> None:
    """Linear then quadratic (a ≤ b) monomials of the pair offset, in units of ``scale``."""
    for a in range(dim):
        out[a] = dx[k, a] / scale
    q = dim
    for a in range(dim):
        for b in range(a, dim):
            out[q] = out[a] * out[b]
            q += 1


@jit
def _dual(start, stop, monomials, prior, multipliers, target, weights) -> float:
    """F(λ) and the weights p_j exp(λ·m_j) at λ."""
    total = 0.0
    width = multipliers.shape[0]
    for k in range(start, stop):
        exponent = 0.0
        for q in range(width):
            exponent += multipliers[q] * monomials[k - start, q]
        weights[k - start] = prior[k - start] * np.exp(min(exponent, _EXPONENT_CAP))
        total += weights[k - start]
    for q in range(width):
        total -= multipliers[q] * target[q]
    return total


@jit
def _residual(start, stop, monomials, weights, target, out) -> float:
    """Σ_j w_j m_j - t into ``out``; returns its largest magnitude."""
    width = target.shape[0]
    for q in range(width):
        out[q] = -target[q]
    for k in range(start, stop):
        for q in range(width):
            out[q] += weights[k - start] * monomials[k - start, q]
    largest = 0.0
    for q in range(width):
        largest = max(largest, abs(out[q]))
    return largest


@jit
def entropy_row(start, stop, indices, dx, r, prior_grad_w, volume, laplacian, work) -> bool:
    """Overwrite one row's pair weights ``laplacian[start:stop]`` with its positive entropy row.

    The prior weights are the standard SPH ones of the kernel gradient ``prior_grad_w``.
    ``work`` is :func:`make_work`'s scratch, sized for the longest row. The row is left as
    it was, and False returned, when no positive quadratic-exact row exists.
    """
    monomials, prior, weights, trial_weights, multipliers, trial, target, gradient, trial_gradient, step_direction, hessian, inverse, scratch = work
    dim = dx.shape[1]
    width = multipliers.shape[0]
    scale = 0.0
    for k in range(start, stop):
        scale = max(scale, r[k])
    if scale == 0.0:
        return False
    for k in range(start, stop):
        rk = r[k]
        projection = 0.0
        for a in range(dim):
            projection += dx[k, a] * prior_grad_w[k, a]
        # r = 0 is the particle itself, which carries no weight
        prior[k - start] = 0.0 if rk == 0.0 else max(-2.0 * volume[indices[k]] * projection * scale * scale / (rk * rk), 0.0)
        _monomials(dx, k, scale, dim, monomials[k - start])
    for q in range(width):
        target[q] = 0.0
        multipliers[q] = 0.0
    q = dim
    for a in range(dim):
        for b in range(a, dim):
            if a == b:
                target[q] = 2.0
            q += 1
    value = _dual(start, stop, monomials, prior, multipliers, target, weights)
    residual = _residual(start, stop, monomials, weights, target, gradient)
    converged = residual <= 2.0 * TOLERANCE
    iteration = 0
    while not converged and iteration < MAX_ITERATIONS:
        iteration += 1
        for p in range(width):
            for q in range(width):
                total = 0.0
                for k in range(start, stop):
                    total += weights[k - start] * monomials[k - start, p] * monomials[k - start, q]
                hessian[p, q] = total
        if invert_small(hessian, inverse, scratch) <= 1e-14:
            return False
        slope = 0.0
        for p in range(width):
            total = 0.0
            for q in range(width):
                total -= inverse[p, q] * gradient[q]
            step_direction[p] = total
            slope += total * gradient[p]
        length = 1.0
        accepted = False
        while length > 1e-12:
            for p in range(width):
                trial[p] = multipliers[p] + length * step_direction[p]
            trial_value = _dual(start, stop, monomials, prior, trial, target, trial_weights)
            trial_residual = _residual(start, stop, monomials, trial_weights, target, trial_gradient)
            # Armijo on the dual, or, near the minimum where F's rounding hides the decrease,
            # a halved moment residual
            if trial_value <= value + 1e-4 * length * slope or trial_residual <= 0.5 * residual:
                accepted = True
                break
            length *= 0.5
        if not accepted:
            break
        value, residual = trial_value, trial_residual
        largest = 0.0
        for p in range(width):
            multipliers[p] = trial[p]
            gradient[p] = trial_gradient[p]
            largest = max(largest, abs(trial[p]))
        for k in range(start, stop):
            weights[k - start] = trial_weights[k - start]
        if largest > DIVERGED:
            return False
        converged = residual <= 2.0 * TOLERANCE
    if not converged:
        return False
    for k in range(start, stop):
        laplacian[k] = weights[k - start] / (scale * scale)
    return True


@jit
def make_work(longest_row: int, dim: int):
    """Scratch arrays for :func:`entropy_row` on rows of up to ``longest_row`` pairs."""
    width = dim + dim * (dim + 1) // 2
    return (
        np.empty((longest_row, width)),
        np.empty(longest_row),
        np.empty(longest_row),
        np.empty(longest_row),
        np.empty(width),
        np.empty(width),
        np.empty(width),
        np.empty(width),
        np.empty(width),
        np.empty(width),
        np.empty((width, width)),
        np.empty((width, width)),
        np.empty((width, width)),
    )
