"""Sparse matrices from pair weights: what every implicit solve assembles."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def pair_matrix(rows: np.ndarray, columns: np.ndarray, values: np.ndarray, diagonal: np.ndarray, n: int) -> sp.csr_matrix:
    """The n × n CSR matrix with ``values`` at (rows, columns) and ``diagonal`` on the diagonal.

    Repeated (row, column) pairs are summed, as a pair operator sums over neighbours.
    """
    everything = np.arange(n)
    rows, columns = np.concatenate([rows, everything]), np.concatenate([columns, everything])
    return sp.coo_matrix((np.concatenate([values, diagonal]), (rows, columns)), shape=(n, n)).tocsr()


def shared_pattern(rows: np.ndarray, columns: np.ndarray, values: np.ndarray, diagonal: np.ndarray, n: int):
    """CSR arrays of several pair matrices with one sparsity pattern (diagonal included).

    Parameters
    ----------
    rows, columns
        (m,) pair positions; repeated pairs are summed.
    values
        (m, k) the k matrices' pair values.
    diagonal
        (n, k) their diagonals.
    n
        Matrix size.

    Returns
    -------
    indptr, indices : int32 arrays of the common pattern (sorted columns)
    data : (nnz, k) float64, matrix c being ``csr_matrix((data[:, c], indices, indptr))``
    """
    everything = np.arange(n, dtype=np.int64)
    all_rows = np.concatenate([np.asarray(rows, dtype=np.int64), everything])
    keys = all_rows * n + np.concatenate([np.asarray(columns, dtype=np.int64), everything])
    unique, inverse = np.unique(keys, return_inverse=True)
    values = np.concatenate([np.asarray(values, dtype=np.float64).reshape(len(rows), -1), np.asarray(diagonal, dtype=np.float64).reshape(n, -1)])
    data = np.stack([np.bincount(inverse, values[:, c], minlength=unique.shape[0]) for c in range(values.shape[1])], axis=1)
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(unique // n, minlength=n), out=indptr[1:])
    return indptr, (unique % n).astype(np.int32), data
