"""Compiled pair weights of the first-order corrected SPH operators.

Gradient (Oger et al. 2007): Γ_ij = V_j L_i ∇W_ij with L_i = [Σ_j V_j ∇W_ij ⊗ (x_j - x_i)]⁻¹.
Laplacian (Fatehi & Manzari 2011): ∇²f_i = B̂_i : Σ_j 2 V_j (e_ij ⊗ ∇W_ij)[(f_i - f_j)/r_ij -
e_ij·∇̂f_i], with the symmetric B̂_i solving B̂_i : (E_i + A_i·L_i·C_i) = -I. Written over pairs,
a_ij = -b_ij / r_ij - c_i·Γ_ij with b_ij = 2 V_j B̂_i : (e_ij ⊗ ∇W_ij) and c_i = Σ_j b_ij e_ij.
Rows with a negative a_ij become the positive quadratic-exact rows of ``_entropy_kernels``.
"""

from __future__ import annotations

import numpy as np

from solver._jit import jit, prange
from solver.operators._entropy_kernels import entropy_row, make_work
from solver.operators._small_matrix import invert_small

_CHUNK = 256


@jit
def _multi_indices(dim: int, rank: int) -> np.ndarray:
    """Sorted multi-indices (i1 ≤ i2 ≤ ...) of a fully symmetric tensor, one per row."""
    count = 1
    for k in range(rank):
        count = count * (dim + k) // (k + 1)
    out = np.zeros((count, rank), dtype=np.int64)
    current = np.zeros(rank, dtype=np.int64)
    for row in range(count):
        out[row, :] = current
        # next non-decreasing tuple
        position = rank - 1
        while position >= 0 and current[position] == dim - 1:
            position -= 1
        if position < 0:
            break
        current[position] += 1
        for later in range(position + 1, rank):
            current[later] = current[position]
    return out


@jit
def _lookup(dim: int, multi: np.ndarray) -> np.ndarray:
    """Flat table from a full index (i1, ..., ik), base ``dim``, to its row in ``multi``."""
    rank = multi.shape[1]
    table = np.empty(dim**rank, dtype=np.int64)
    for flat in range(dim**rank):
        digits = np.empty(rank, dtype=np.int64)
        rest = flat
        for position in range(rank - 1, -1, -1):
            digits[position] = rest % dim
            rest //= dim
        digits.sort()
        for row in range(multi.shape[0]):
            same = True
            for position in range(rank):
                if multi[row, position] != digits[position]:
                    same = False
                    break
            if same:
                table[flat] = row
                break
    return table


@jit
def _accumulate_moments_2d(start, stop, indices, dx, r, grad_w, volume, sum2, sum_a, sum_c, sum_e):
    """Distinct components of M, A, C and E over one row's pairs in 2D (scalars in registers)."""
    m00 = m01 = m11 = 0.0
    a000 = a001 = a011 = a111 = 0.0
    c000 = c001 = c011 = c111 = 0.0
    e0000 = e0001 = e0011 = e0111 = e1111 = 0.0
    for k in range(start, stop):
        rk = r[k]
        if rk == 0.0:
            continue
        inverse = 1.0 / rk
        x0 = dx[k, 0] * inverse
        x1 = dx[k, 1] * inverse
        w = volume[indices[k]] * (grad_w[k, 0] * x0 + grad_w[k, 1] * x1)
        wr = w * rk
        wrr = wr * rk
        p00, p01, p11 = x0 * x0, x0 * x1, x1 * x1
        m00 += wr * p00
        m01 += wr * p01
        m11 += wr * p11
        t000, t001, t011, t111 = p00 * x0, p00 * x1, p01 * x1, p11 * x1
        a000 += w * t000
        a001 += w * t001
        a011 += w * t011
        a111 += w * t111
        c000 += wrr * t000
        c001 += wrr * t001
        c011 += wrr * t011
        c111 += wrr * t111
        e0000 += wr * p00 * p00
        e0001 += wr * p00 * p01
        e0011 += wr * p00 * p11
        e0111 += wr * p01 * p11
        e1111 += wr * p11 * p11
    sum2[0], sum2[1], sum2[2] = m00, m01, m11
    sum_a[0], sum_a[1], sum_a[2], sum_a[3] = a000, a001, a011, a111
    sum_c[0], sum_c[1], sum_c[2], sum_c[3] = c000, c001, c011, c111
    sum_e[0], sum_e[1], sum_e[2], sum_e[3], sum_e[4] = e0000, e0001, e0011, e0111, e1111


@jit
def _accumulate_moments_3d(start, stop, indices, dx, r, grad_w, volume, sum2, sum_a, sum_c, sum_e):
    """Distinct components of M, A, C and E over one row's pairs in 3D (scalars in registers)."""
    m00 = m01 = m02 = m11 = m12 = m22 = 0.0
    a000 = a001 = a002 = a011 = a012 = a022 = a111 = a112 = a122 = a222 = 0.0
    c000 = c001 = c002 = c011 = c012 = c022 = c111 = c112 = c122 = c222 = 0.0
    e0000 = e0001 = e0002 = e0011 = e0012 = e0022 = e0111 = e0112 = 0.0
    e0122 = e0222 = e1111 = e1112 = e1122 = e1222 = e2222 = 0.0
    for k in range(start, stop):
        rk = r[k]
        if rk == 0.0:
            continue
        inverse = 1.0 / rk
        x0 = dx[k, 0] * inverse
        x1 = dx[k, 1] * inverse
        x2 = dx[k, 2] * inverse
        w = volume[indices[k]] * (grad_w[k, 0] * x0 + grad_w[k, 1] * x1 + grad_w[k, 2] * x2)
        wr = w * rk
        wrr = wr * rk
        p00, p01, p02, p11, p12, p22 = x0 * x0, x0 * x1, x0 * x2, x1 * x1, x1 * x2, x2 * x2
        m00 += wr * p00
        m01 += wr * p01
        m02 += wr * p02
        m11 += wr * p11
        m12 += wr * p12
        m22 += wr * p22
        t000, t001, t002, t011, t012 = p00 * x0, p00 * x1, p00 * x2, p01 * x1, p01 * x2
        t022, t111, t112, t122, t222 = p02 * x2, p11 * x1, p11 * x2, p12 * x2, p22 * x2
        a000 += w * t000
        a001 += w * t001
        a002 += w * t002
        a011 += w * t011
        a012 += w * t012
        a022 += w * t022
        a111 += w * t111
        a112 += w * t112
        a122 += w * t122
        a222 += w * t222
        c000 += wrr * t000
        c001 += wrr * t001
        c002 += wrr * t002
        c011 += wrr * t011
        c012 += wrr * t012
        c022 += wrr * t022
        c111 += wrr * t111
        c112 += wrr * t112
        c122 += wrr * t122
        c222 += wrr * t222
        e0000 += wr * p00 * p00
        e0001 += wr * p00 * p01
        e0002 += wr * p00 * p02
        e0011 += wr * p00 * p11
        e0012 += wr * p00 * p12
        e0022 += wr * p00 * p22
        e0111 += wr * p01 * p11
        e0112 += wr * p01 * p12
        e0122 += wr * p01 * p22
        e0222 += wr * p02 * p22
        e1111 += wr * p11 * p11
        e1112 += wr * p11 * p12
        e1122 += wr * p11 * p22
        e1222 += wr * p12 * p22
        e2222 += wr * p22 * p22
    sum2[0], sum2[1], sum2[2], sum2[3], sum2[4], sum2[5] = m00, m01, m02, m11, m12, m22
    sum_a[0], sum_a[1], sum_a[2], sum_a[3], sum_a[4] = a000, a001, a002, a011, a012
    sum_a[5], sum_a[6], sum_a[7], sum_a[8], sum_a[9] = a022, a111, a112, a122, a222
    sum_c[0], sum_c[1], sum_c[2], sum_c[3], sum_c[4] = c000, c001, c002, c011, c012
    sum_c[5], sum_c[6], sum_c[7], sum_c[8], sum_c[9] = c022, c111, c112, c122, c222
    sum_e[0], sum_e[1], sum_e[2], sum_e[3], sum_e[4] = e0000, e0001, e0002, e0011, e0012
    sum_e[5], sum_e[6], sum_e[7], sum_e[8], sum_e[9] = e0022, e0111, e0112, e0122, e0222
    sum_e[10], sum_e[11], sum_e[12], sum_e[13], sum_e[14] = e1111, e1112, e1122, e1222, e2222


@jit
def _row_weights_2d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian):
    """Γ_ij = V_j L_i ∇W_ij and a_ij = -b_ij / r_ij - c_i·Γ_ij over one row's pairs in 2D."""
    l00, l01, l10, l11 = correction[0, 0], correction[0, 1], correction[1, 0], correction[1, 1]
    b00, b01, b11 = b_hat[0, 0], b_hat[0, 1], b_hat[1, 1]
    c0 = c1 = 0.0
    for k in range(start, stop):
        vj = volume[indices[k]]
        g0, g1 = grad_w[k, 0], grad_w[k, 1]
        gradient[k, 0] = vj * (l00 * g0 + l01 * g1)
        gradient[k, 1] = vj * (l10 * g0 + l11 * g1)
        rk = r[k]
        if rk == 0.0:
            laplacian[k] = 0.0
            continue
        inverse = 1.0 / rk
        d0, d1 = dx[k, 0], dx[k, 1]
        b_ij = 2.0 * vj * inverse * (d0 * (b00 * g0 + b01 * g1) + d1 * (b01 * g0 + b11 * g1))
        laplacian[k] = b_ij
        c0 += b_ij * d0 * inverse
        c1 += b_ij * d1 * inverse
    for k in range(start, stop):
        if r[k] != 0.0:
            laplacian[k] = -laplacian[k] / r[k] - (c0 * gradient[k, 0] + c1 * gradient[k, 1])


@jit
def _row_weights_3d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian):
    """Γ_ij = V_j L_i ∇W_ij and a_ij = -b_ij / r_ij - c_i·Γ_ij over one row's pairs in 3D."""
    l00, l01, l02 = correction[0, 0], correction[0, 1], correction[0, 2]
    l10, l11, l12 = correction[1, 0], correction[1, 1], correction[1, 2]
    l20, l21, l22 = correction[2, 0], correction[2, 1], correction[2, 2]
    b00, b01, b02 = b_hat[0, 0], b_hat[0, 1], b_hat[0, 2]
    b11, b12, b22 = b_hat[1, 1], b_hat[1, 2], b_hat[2, 2]
    c0 = c1 = c2 = 0.0
    for k in range(start, stop):
        vj = volume[indices[k]]
        g0, g1, g2 = grad_w[k, 0], grad_w[k, 1], grad_w[k, 2]
        gradient[k, 0] = vj * (l00 * g0 + l01 * g1 + l02 * g2)
        gradient[k, 1] = vj * (l10 * g0 + l11 * g1 + l12 * g2)
        gradient[k, 2] = vj * (l20 * g0 + l21 * g1 + l22 * g2)
        rk = r[k]
        if rk == 0.0:
            laplacian[k] = 0.0
            continue
        inverse = 1.0 / rk
        d0, d1, d2 = dx[k, 0], dx[k, 1], dx[k, 2]
        contraction = (
            d0 * (b00 * g0 + b01 * g1 + b02 * g2)
            + d1 * (b01 * g0 + b11 * g1 + b12 * g2)
            + d2 * (b02 * g0 + b12 * g1 + b22 * g2)
        )
        b_ij = 2.0 * vj * inverse * contraction
        laplacian[k] = b_ij
        c0 += b_ij * d0 * inverse
        c1 += b_ij * d1 * inverse
        c2 += b_ij * d2 * inverse
    for k in range(start, stop):
        if r[k] != 0.0:
            laplacian[k] = -laplacian[k] / r[k] - (c0 * gradient[k, 0] + c1 * gradient[k, 1] + c2 * gradient[k, 2])


@jit(parallel=True)
def corrected_weights(
    indptr: np.ndarray,
    indices: np.ndarray,
    dx: np.ndarray,
    r: np.ndarray,
    grad_w: np.ndarray,
    volume: np.ndarray,
    min_rcond: float,
    entropy_rows: bool,
    prior_grad_w: np.ndarray,
):
    """Gradient and Laplacian pair weights of the corrected family.

    The kernels are radial, ∇W_ij = W'(r_ij) e_ij, so every moment tensor is a fully symmetric
    sum of products of e_ij: M = -Σ V W' r e⊗e, A = Σ V W' e⊗e⊗e, C = Σ V W' r² e⊗e⊗e,
    E = Σ V W' r e⊗e⊗e⊗e. Only their distinct components are accumulated over the pairs (41
    instead of 144 in 3D, in explicit per-dimension loops that keep them in registers); the
    full tensors are expanded once per particle. The components are ordered as
    :func:`_multi_indices` lists them.

    A particle whose gradient correction matrix has a reciprocal condition number below
    ``min_rcond`` keeps L_i = I (the standard gradient); one whose Laplacian system does
    keeps B̂_i = I (the standard Laplacian with the gradient term). Both are flagged. So does
    a particle whose corrected Laplacian row has a diagonal -Σ_j a_ij ≥ 0: on a lattice
    perturbed by 0.3 dx (nx 20, h 0.75 dx, seed 0) one particle of 400 had +6824 (the others
    -20877 to -1151), which gave the Laplacian one real eigenvalue +5150 (the rest ≤ -2e-12),
    an unbounded backward-Euler step (I - νΔt L)⁻¹ at νΔt = 1/5150 and an amplification
    |1 + νΔtλ/2| / |1 - νΔtλ/2| = 1.76 of Crank–Nicolson at ten times the explicit viscous
    step. With the fallback the largest real part is -2e-12
    (``tests/solver/test_disorder_stability.py``).

    With ``entropy_rows``, a row with a negative pair weight (or a fallback) is then
    replaced, where one exists, by the positive quadratic-exact row of maximum entropy
    (:func:`entropy_row`), whose Gershgorin disc lies in the closed left half-plane; such a
    row is flagged in ``laplacian_entropy`` and is not a fallback. On a lattice, and at
    h ≥ 1 dx on a lattice perturbed by 0.1 dx, every corrected row is positive already and
    none is replaced. The entropy row's prior weights come from ``prior_grad_w`` (``grad_w``
    itself but on rows whose support was widened: the kernel at a larger h there). A row
    that keeps a negative weight is flagged in ``laplacian_negative``.

    Returns
    -------
    gradient : (n_pairs, dim) Γ_ij
    laplacian : (n_pairs,) a_ij
    gradient_fallback, laplacian_fallback, laplacian_entropy, laplacian_negative : (N,) uint8 flags
    """
    n = indptr.shape[0] - 1
    dim = dx.shape[1]
    n_pairs = r.shape[0]
    gradient = np.empty((n_pairs, dim))
    laplacian = np.empty(n_pairs)
    gradient_fallback = np.zeros(n, dtype=np.uint8)
    laplacian_fallback = np.zeros(n, dtype=np.uint8)
    laplacian_entropy = np.zeros(n, dtype=np.uint8)
    laplacian_negative = np.zeros(n, dtype=np.uint8)
    longest_row = 0
    for i in range(n):
        longest_row = max(longest_row, indptr[i + 1] - indptr[i])
    rank2 = _multi_indices(dim, 2)
    rank3 = _multi_indices(dim, 3)
    rank4 = _multi_indices(dim, 4)
    full3 = _lookup(dim, rank3)
    full4 = _lookup(dim, rank4)
    n_sym, n3, n4 = rank2.shape[0], rank3.shape[0], rank4.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        sum2 = np.empty(n_sym)
        sum_a = np.empty(n3)
        sum_c = np.empty(n3)
        sum_e = np.empty(n4)
        moment = np.empty((dim, dim))
        correction = np.empty((dim, dim))
        work = np.empty((n_sym, n_sym))
        corrected_c = np.empty((dim, dim, dim))
        system = np.empty((n_sym, n_sym))
        system_inverse = np.empty((n_sym, n_sym))
        b_hat = np.empty((dim, dim))
        entropy_work = make_work(longest_row, dim)
        for i in range(chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK)):
            start, stop = indptr[i], indptr[i + 1]
            if dim == 2:
                _accumulate_moments_2d(start, stop, indices, dx, r, grad_w, volume, sum2, sum_a, sum_c, sum_e)
            else:
                _accumulate_moments_3d(start, stop, indices, dx, r, grad_w, volume, sum2, sum_a, sum_c, sum_e)
            for u in range(n_sym):
                a, b = rank2[u, 0], rank2[u, 1]
                moment[a, b] = -sum2[u]
                moment[b, a] = -sum2[u]
            rcond = invert_small(moment, correction, work[:dim, :dim])
            if rcond < min_rcond:
                gradient_fallback[i] = 1
                for a in range(dim):
                    for b in range(dim):
                        correction[a, b] = 1.0 if a == b else 0.0
            # L·C: the corrected gradient's response to a quadratic field
            for a in range(dim):
                for c in range(dim):
                    for d in range(dim):
                        total = 0.0
                        for b in range(dim):
                            total += correction[a, b] * sum_c[full3[(c * dim + d) * dim + b]]
                        corrected_c[a, c, d] = total
            # B̂ : T = -I with T_mncd = E_mdcn + A_man (L·C)_acd, for symmetric B̂ and test
            # fields; the rows are the symmetric pairs (c, d), the columns those of B̂
            for row in range(n_sym):
                c, d = rank2[row, 0], rank2[row, 1]
                for col in range(n_sym):
                    m, q = rank2[col, 0], rank2[col, 1]
                    value = sum_e[full4[((m * dim + d) * dim + c) * dim + q]]
                    for a in range(dim):
                        value += sum_a[full3[(m * dim + a) * dim + q]] * 0.5 * (corrected_c[a, c, d] + corrected_c[a, d, c])
                    system[row, col] = value if m == q else 2.0 * value
            rcond = invert_small(system, system_inverse, work)
            if rcond < min_rcond:
                laplacian_fallback[i] = 1
                for a in range(dim):
                    for b in range(dim):
                        b_hat[a, b] = 1.0 if a == b else 0.0
            else:
                for col in range(n_sym):
                    total = 0.0
                    for row in range(n_sym):
                        if rank2[row, 0] == rank2[row, 1]:
                            total -= system_inverse[col, row]
                    m, q = rank2[col, 0], rank2[col, 1]
                    b_hat[m, q] = total
                    b_hat[q, m] = total
            if dim == 2:
                _row_weights_2d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian)
            else:
                _row_weights_3d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian)
            if laplacian_fallback[i] == 0 and not _negative_diagonal(laplacian[start:stop]):
                # a well-conditioned B̂_i can still flip the row: ∂(∇²f)_i/∂f_i = -Σ_j a_ij ≥ 0,
                # an eigenvalue of the Laplacian with positive real part (see corrected_weights)
                laplacian_fallback[i] = 1
                for a in range(dim):
                    for b in range(dim):
                        b_hat[a, b] = 1.0 if a == b else 0.0
                if dim == 2:
                    _row_weights_2d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian)
                else:
                    _row_weights_3d(start, stop, indices, dx, r, grad_w, volume, correction, b_hat, gradient, laplacian)
            negative = _has_negative_weight(laplacian[start:stop])
            if entropy_rows and (laplacian_fallback[i] == 1 or negative) and entropy_row(
                start, stop, indices, dx, r, prior_grad_w, volume, laplacian, entropy_work
            ):
                laplacian_entropy[i] = 1
                laplacian_fallback[i] = 0
                negative = False
            laplacian_negative[i] = negative
    return gradient, laplacian, gradient_fallback, laplacian_fallback, laplacian_entropy, laplacian_negative


@jit
def _negative_diagonal(weights: np.ndarray) -> bool:
    """Whether a row's Laplacian diagonal -Σ_j a_ij is negative."""
    total = 0.0
    for k in range(weights.shape[0]):
        total += weights[k]
    return total > 0.0


@jit
def _has_negative_weight(weights: np.ndarray) -> bool:
    """Whether a row has a pair weight below -1e-12 of its largest (rounding is not negative)."""
    largest = 0.0
    for k in range(weights.shape[0]):
        largest = max(largest, abs(weights[k]))
    for k in range(weights.shape[0]):
        if weights[k] < -1e-12 * largest:
            return True
    return False
