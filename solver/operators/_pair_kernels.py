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
def pattern_with_diagonal(indptr: np.ndarray, indices: np.ndarray):
    """The CSR pattern of the neighbour lists with each row's diagonal inserted in order.

    Parameters
    ----------
    indptr, indices
        Neighbour lists without the particle itself, indices sorted within each row.

    Returns
    -------
    row_ptr, columns : int32 arrays (diagonal included, sorted)
    position : (n_pairs,) where each pair's value goes in ``columns``
    diagonal : (N,) where each row's diagonal goes
    """
    n = indptr.shape[0] - 1
    row_ptr = np.empty(n + 1, dtype=np.int32)
    for i in range(n + 1):
        row_ptr[i] = indptr[i] + i
    columns = np.empty(row_ptr[n], dtype=np.int32)
    position = np.empty(indices.shape[0], dtype=np.int64)
    diagonal = np.empty(n, dtype=np.int64)
    for i in prange(n):
        start, stop = indptr[i], indptr[i + 1]
        split = start
        while split < stop and indices[split] < i:
            split += 1
        diagonal[i] = row_ptr[i] + split - start
        columns[diagonal[i]] = i
        for k in range(start, stop):
            position[k] = row_ptr[i] + k - start + (1 if k >= split else 0)
            columns[position[k]] = indices[k]
    return row_ptr, columns, position, diagonal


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
    row_ptr, columns, position, diagonal = pattern_with_diagonal(indptr, indices)
    n_components = weights.shape[1]
    data = np.empty((n_components, columns.shape[0]))
    for i in prange(indptr.shape[0] - 1):
        for c in range(n_components):
            total = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                data[c, position[k]] = weights[k, c]
                total += weights[k, c]
            data[c, diagonal[i]] = -total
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
    row_ptr, columns, position, diagonal = pattern_with_diagonal(indptr, indices)
    dim = gradient_weights.shape[1]
    laplacian = np.empty(columns.shape[0])
    gradient = np.empty((columns.shape[0], dim))
    for i in prange(indptr.shape[0] - 1):
        total = 0.0
        for a in range(dim):
            gradient[diagonal[i], a] = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            laplacian[position[k]] = laplacian_weights[k]
            total += laplacian_weights[k]
            for a in range(dim):
                gradient[position[k], a] = gradient_weights[k, a]
                gradient[diagonal[i], a] -= gradient_weights[k, a]
        laplacian[diagonal[i]] = -total
    return row_ptr, columns, laplacian, gradient
