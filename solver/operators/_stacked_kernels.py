"""Compiled products of CSR matrices that share one sparsity pattern.

A fluid particle's gradient weights (one per axis) and its Laplacian weights share one
neighbour list, so the operators a flow step applies read each column index once: the
gradient streams its dim weights per entry together, the Laplacian of a vector field all its
components in one pass. :func:`make_stacked_kernels` builds the kernels for one spatial
dimension, so that the per-axis sums are scalar accumulators the compiler keeps in registers.
The products are memory-bound: a gradient or a divergence reads 4 + 8·dim bytes per entry
against a scalar product's 12, and costs about that ratio of one.

Index arrays are unsigned: with signed ones numba checks every ``f[j]`` for a negative
(wrap-around) index, which made a plain CSR product 2.1 times slower than scipy's (measured
at N = 160 000; 0.94 times with unsigned indices).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from solver._jit import jit


def make_stacked_kernels(dim: int) -> SimpleNamespace:
    """Kernels over a CSR pattern (indptr, indices: unsigned) and its values.

    ``data`` (nnz, dim) holds the ∂_a weights of a gradient matrix, ``values`` (nnz,) those of
    a scalar matrix such as the Laplacian. Every kernel writes into ``out`` and returns it.

    The kernels run on one thread. They are called between scipy and pyamg products in every
    time step, and numba's OpenMP threads spin after each parallel region, competing with
    that serial work: with parallel kernels on the 2-core machine an implicit2 step at
    N = 40 000 took 46 ms against 21 ms with serial ones.

    Returns
    -------
    SimpleNamespace with
        ``gradient(indptr, indices, data, f, out)``: out[i, a] = Σ_k data[k, a] f[j_k];
        ``divergence(indptr, indices, data, u, out)``: out[i] = Σ_k Σ_a data[k, a] u[j_k, a];
        ``convection(indptr, indices, data, u, wall, out)``:
        out[i, c] = Σ_a u[i, a] (Σ_k data[k, a] u[j_k, c] + wall[a, i, c]), the (u·∇)u of
        docs/design.md with ``wall`` the affine (wall) part of ∂_a u_c, shape (dim, n, dim), or
        shape (0, 0, 0) without walls;
        ``vector_product(indptr, indices, values, u, out)``: out[i, c] = Σ_k values[k] u[j_k, c]
        for the dim columns of u;
        ``rows_product(indptr, indices, values, u, out)``: out[c, i] = Σ_k values[k] u[c, j_k]
        for the dim rows c of u (a block of dim vectors stored one after the other);
        ``tensor_gradient(indptr, indices, data, f, out)``: out[i, m, a] = Σ_k data[k, a] f[j_k, m]
        for every column m of f.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    three = dim == 3

    @jit
    def gradient(indptr, indices, data, f, out):
        for i in range(indptr.shape[0] - 1):
            g0 = g1 = g2 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                value = f[indices[k]]
                g0 += data[k, 0] * value
                g1 += data[k, 1] * value
                if three:
                    g2 += data[k, 2] * value
            out[i, 0] = g0
            out[i, 1] = g1
            if three:
                out[i, 2] = g2
        return out

    @jit
    def divergence(indptr, indices, data, u, out):
        for i in range(indptr.shape[0] - 1):
            total = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                total += data[k, 0] * u[j, 0] + data[k, 1] * u[j, 1]
                if three:
                    total += data[k, 2] * u[j, 2]
            out[i] = total
        return out

    @jit
    def convection(indptr, indices, data, u, wall, out):
        has_wall = wall.shape[0] > 0
        for i in range(indptr.shape[0] - 1):
            start, stop = indptr[i], indptr[i + 1]
            for c in range(dim):
                g0 = g1 = g2 = 0.0
                for k in range(start, stop):
                    value = u[indices[k], c]
                    g0 += data[k, 0] * value
                    g1 += data[k, 1] * value
                    if three:
                        g2 += data[k, 2] * value
                if has_wall:
                    g0 += wall[0, i, c]
                    g1 += wall[1, i, c]
                    if three:
                        g2 += wall[2, i, c]
                total = u[i, 0] * g0 + u[i, 1] * g1
                if three:
                    total += u[i, 2] * g2
                out[i, c] = total
        return out

    @jit
    def vector_product(indptr, indices, values, u, out):
        for i in range(indptr.shape[0] - 1):
            l0 = l1 = l2 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j, value = indices[k], values[k]
                l0 += value * u[j, 0]
                l1 += value * u[j, 1]
                if three:
                    l2 += value * u[j, 2]
            out[i, 0] = l0
            out[i, 1] = l1
            if three:
                out[i, 2] = l2
        return out

    @jit
    def rows_product(indptr, indices, values, u, out):
        for i in range(indptr.shape[0] - 1):
            l0 = l1 = l2 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j, value = indices[k], values[k]
                l0 += value * u[0, j]
                l1 += value * u[1, j]
                if three:
                    l2 += value * u[2, j]
            out[0, i] = l0
            out[1, i] = l1
            if three:
                out[2, i] = l2
        return out

    @jit
    def tensor_gradient(indptr, indices, data, f, out):
        for i in range(indptr.shape[0] - 1):
            start, stop = indptr[i], indptr[i + 1]
            for m in range(f.shape[1]):
                g0 = g1 = g2 = 0.0
                for k in range(start, stop):
                    value = f[indices[k], m]
                    g0 += data[k, 0] * value
                    g1 += data[k, 1] * value
                    if three:
                        g2 += data[k, 2] * value
                out[i, m, 0] = g0
                out[i, m, 1] = g1
                if three:
                    out[i, m, 2] = g2
        return out

    return SimpleNamespace(
        tensor_gradient=tensor_gradient,
        gradient=gradient, divergence=divergence, convection=convection, vector_product=vector_product, rows_product=rows_product
    )
