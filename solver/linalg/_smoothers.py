"""Compiled Gauss–Seidel sweeps for the multigrid cycles of :mod:`solver.linalg.krylov`.

The same sweeps as pyamg's ``gauss_seidel`` smoother (forward: rows in increasing order,
backward: decreasing), x_i ← x_i + (b_i - Σ_j A_ij x_j) / A_ii, over CSR arrays with unsigned
indices (signed ones make numba check every x[j] for a wrap-around index). Measured at
N = 160 000 on the nine-entry lattice Laplacian: 1.25-1.45 SpMV a sweep against pyamg's 1.9.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from solver._jit import jit


@jit
def forward_sweep(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, inverse_diagonal: np.ndarray, x: np.ndarray, b: np.ndarray) -> None:
    """One forward Gauss–Seidel sweep of A x = b, in place."""
    for i in range(indptr.shape[0] - 1):
        residual = b[i]
        for k in range(indptr[i], indptr[i + 1]):
            residual -= data[k] * x[indices[k]]
        x[i] += residual * inverse_diagonal[i]


@jit
def backward_sweep(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, inverse_diagonal: np.ndarray, x: np.ndarray, b: np.ndarray) -> None:
    """One backward Gauss–Seidel sweep of A x = b, in place."""
    for i in range(indptr.shape[0] - 2, -1, -1):
        residual = b[i]
        for k in range(indptr[i], indptr[i + 1]):
            residual -= data[k] * x[indices[k]]
        x[i] += residual * inverse_diagonal[i]


class GaussSeidel:
    """Forward or backward sweeps on one matrix, called like a pyamg smoother: ``smoother(A, x, b)``.

    Parameters
    ----------
    matrix
        CSR matrix with a nonzero diagonal.
    sweep
        ``forward`` or ``backward``.
    """

    def __init__(self, matrix, sweep: str) -> None:
        if sweep not in ("forward", "backward"):
            raise ValueError(f"unknown sweep {sweep!r}; allowed: forward, backward")
        matrix = matrix.tocsr()
        matrix.sort_indices()
        diagonal = matrix.diagonal()
        if np.any(diagonal == 0):
            raise ValueError("Gauss-Seidel needs a nonzero diagonal")
        self._arrays = (matrix.indptr.astype(np.uint64), matrix.indices.astype(np.uint32), np.ascontiguousarray(matrix.data, dtype=np.float64), 1.0 / diagonal)
        self._sweep = forward_sweep if sweep == "forward" else backward_sweep

    def __call__(self, _matrix, x: np.ndarray, b: np.ndarray) -> None:
        self._sweep(*self._arrays, x, b)


def load_sweeps() -> None:
    """Give both sweeps their machine code for the arrays :class:`GaussSeidel` passes: compiled, or loaded from numba's cache.

    A multigrid hierarchy smooths only on levels above its ``max_coarse`` rows (500 in
    :mod:`solver.flow.model`): a run below that size never calls the sweeps, nor do a
    campaign's warm-up runs (``nx`` at most 16), which call this instead, on a 1 x 1 system.
    """
    for sweep in ("forward", "backward"):
        GaussSeidel(sp.csr_matrix(np.ones((1, 1))), sweep)(None, np.zeros(1), np.ones(1))
