"""Compiled kernels shared by every operator family.

Every SPH operator here is written over pair weights on the neighbour lists:

    ∇f_i  = Σ_j Γ_ij (f_j - f_i)          (Γ_ij: a vector per pair)
    ∇²f_i = Σ_j a_ij (f_j - f_i)          (a_ij: a scalar per pair)

so applying an operator and assembling its CSR matrix (off-diagonal entries the pair weights,
the diagonal minus their row sum) are the same for the standard and the corrected families;
the families differ only in how they compute the weights.
"""

from __future__ import annotations

import numpy as np

from solver._jit import jit, prange


@jit(parallel=True)
def apply_scalar_weights(indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Σ_j a_ij (f_j - f_i) for every row i."""
    n = indptr.shape[0] - 1
    out = np.empty(n)
    for i in prange(n):
        total = 0.0
        fi = f[i]
        for k in range(indptr[i], indptr[i + 1]):
            total += weights[k] * (f[indices[k]] - fi)
        out[i] = total
    return out


@jit(parallel=True)
def apply_vector_weights(indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Σ_j Γ_ij (f_j - f_i) for every row i: the gradient of a scalar field, shape (N, dim)."""
    n = indptr.shape[0] - 1
    dim = weights.shape[1]
    out = np.zeros((n, dim))
    for i in prange(n):
        fi = f[i]
        for k in range(indptr[i], indptr[i + 1]):
            df = f[indices[k]] - fi
            for a in range(dim):
                out[i, a] += weights[k, a] * df
    return out


@jit(parallel=True)
def apply_divergence(indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Σ_j Γ_ij · (u_j - u_i) for every row i: the divergence of a vector field (N, dim)."""
    n = indptr.shape[0] - 1
    dim = weights.shape[1]
    out = np.empty(n)
    for i in prange(n):
        total = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            for a in range(dim):
                total += weights[k, a] * (u[j, a] - u[i, a])
        out[i] = total
    return out


@jit(parallel=True)
def assemble_with_diagonal(indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray):
    """CSR arrays of the operators Σ_j w_ij (f_j - f_i), one per column of ``weights``.

    Parameters
    ----------
    indptr, indices
        Neighbour lists without the particle itself, indices sorted within each row.
    weights
        Pair weights, shape (n_pairs, n_components).

    Returns
    -------
    row_ptr, columns : int32 arrays shared by all components (diagonal included, sorted)
    data : float64 array (n_components, n_pairs + N)
    """
    n = indptr.shape[0] - 1
    n_components = weights.shape[1]
    row_ptr = np.empty(n + 1, dtype=np.int32)
    for i in range(n + 1):
        row_ptr[i] = indptr[i] + i
    nnz = row_ptr[n]
    columns = np.empty(nnz, dtype=np.int32)
    data = np.empty((n_components, nnz))
    for i in prange(n):
        start, stop = indptr[i], indptr[i + 1]
        out = row_ptr[i]
        # position of the diagonal among the sorted neighbours
        split = start
        while split < stop and indices[split] < i:
            split += 1
        for k in range(start, split):
            columns[out + k - start] = indices[k]
            for c in range(n_components):
                data[c, out + k - start] = weights[k, c]
        diagonal = out + split - start
        columns[diagonal] = i
        for c in range(n_components):
            total = 0.0
            for k in range(start, stop):
                total += weights[k, c]
            data[c, diagonal] = -total
        for k in range(split, stop):
            columns[out + k - start + 1] = indices[k]
            for c in range(n_components):
                data[c, out + k - start + 1] = weights[k, c]
    return row_ptr, columns, data


@jit(parallel=True)
def assemble_stacked(indptr: np.ndarray, indices: np.ndarray, laplacian_weights: np.ndarray, gradient_weights: np.ndarray):
    """CSR arrays of the Laplacian and gradient operators Σ_j w_ij (f_j - f_i) on one pattern.

    The layout of :mod:`solver.operators._stacked_kernels`: the same rows as
    :func:`assemble_with_diagonal`, with the Laplacian's values (nnz,) and the gradient's
    (nnz, dim) kept apart instead of stacked into one (components, nnz) array.

    Returns
    -------
    row_ptr, columns : int32 arrays (diagonal included, sorted)
    laplacian : (nnz,) float64
    gradient : (nnz, dim) float64
    """
    n = indptr.shape[0] - 1
    dim = gradient_weights.shape[1]
    row_ptr = np.empty(n + 1, dtype=np.int32)
    for i in range(n + 1):
        row_ptr[i] = indptr[i] + i
    nnz = row_ptr[n]
    columns = np.empty(nnz, dtype=np.int32)
    laplacian = np.empty(nnz)
    gradient = np.empty((nnz, dim))
    for i in prange(n):
        start, stop = indptr[i], indptr[i + 1]
        out = row_ptr[i]
        split = start
        while split < stop and indices[split] < i:
            split += 1
        diagonal = out + split - start
        columns[diagonal] = i
        total = 0.0
        for a in range(dim):
            gradient[diagonal, a] = 0.0
        for k in range(start, stop):
            position = out + k - start + (1 if k >= split else 0)
            columns[position] = indices[k]
            laplacian[position] = laplacian_weights[k]
            total += laplacian_weights[k]
            for a in range(dim):
                gradient[position, a] = gradient_weights[k, a]
                gradient[diagonal, a] -= gradient_weights[k, a]
        laplacian[diagonal] = -total
    return row_ptr, columns, laplacian, gradient
