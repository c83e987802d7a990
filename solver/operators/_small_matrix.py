"""Compiled inversion of the small dense systems of the corrected operators."""

from __future__ import annotations

import numpy as np

from solver._jit import jit


@jit
def invert_small(matrix: np.ndarray, inverse: np.ndarray, work: np.ndarray) -> float:
    """Invert a small dense matrix by Gauss–Jordan with partial pivoting.

    Returns the reciprocal condition number in the 1-norm (0 when singular); ``inverse`` is
    filled only when it is positive.
    """
    n = matrix.shape[0]
    norm = _one_norm(matrix)
    if norm == 0.0:
        return 0.0
    for row in range(n):
        for col in range(n):
            work[row, col] = matrix[row, col]
            inverse[row, col] = 1.0 if row == col else 0.0
    for col in range(n):
        pivot_row = col
        for row in range(col + 1, n):
            if abs(work[row, col]) > abs(work[pivot_row, col]):
                pivot_row = row
        pivot = work[pivot_row, col]
        if abs(pivot) <= 1e-300:
            return 0.0
        if pivot_row != col:
            for k in range(n):
                work[col, k], work[pivot_row, k] = work[pivot_row, k], work[col, k]
                inverse[col, k], inverse[pivot_row, k] = inverse[pivot_row, k], inverse[col, k]
        scale = 1.0 / pivot
        for k in range(n):
            work[col, k] *= scale
            inverse[col, k] *= scale
        for row in range(n):
            if row != col:
                factor = work[row, col]
                if factor != 0.0:
                    for k in range(n):
                        work[row, k] -= factor * work[col, k]
                        inverse[row, k] -= factor * inverse[col, k]
    return 1.0 / (norm * _one_norm(inverse))


@jit
def _one_norm(matrix: np.ndarray) -> float:
    """The largest column sum of magnitudes."""
    norm = 0.0
    for col in range(matrix.shape[1]):
        total = 0.0
        for row in range(matrix.shape[0]):
            total += abs(matrix[row, col])
        norm = max(norm, total)
    return norm
