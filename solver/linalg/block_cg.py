"""Diagonally preconditioned CG on several right-hand sides at once.

The Helmholtz systems (I - c∇²) u_c = b_c of the velocity components share one matrix. When
it is symmetric and well conditioned (small c, see ``FlowModel.helmholtz_solver``), one or two
Jacobi-CG iterations solve each of them; what costs then is the per-solve overhead: the
initial residual, the final true-residual check and the Python of a generic Krylov loop, once
per component. Here the components advance together (independent CG recurrences, one
product with the whole block a step), so those costs are paid once for the block.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from solver.linalg.krylov import SolveInfo


class BlockJacobiCG:
    """CG with diagonal scaling, column by column, on a block of right-hand sides.

    Parameters
    ----------
    apply
        X (k, n) -> A applied to each row of X, (k, n), for the symmetric positive definite A.
        The block is stored row by row so that the per-vector reductions run over
        contiguous memory.
    diagonal
        (n,) the diagonal of A (positive).
    rtol
        Relative residual tolerance of every vector, ‖b_c - A x_c‖ ≤ rtol ‖b_c‖.
    maxiter
        Iteration limit.
    """

    def __init__(self, apply: Callable[[np.ndarray], np.ndarray], diagonal: np.ndarray, rtol: float, maxiter: int = 500) -> None:
        diagonal = np.asarray(diagonal, dtype=np.float64)
        if not np.all(diagonal > 0):
            raise ValueError("the diagonal of a Jacobi-preconditioned CG matrix must be positive")
        if not (rtol > 0 and maxiter > 0):
            raise ValueError("rtol and maxiter must be > 0")
        self._apply, self._inverse = apply, 1.0 / diagonal
        self.rtol, self.maxiter = float(rtol), int(maxiter)

    def solve(self, rhs: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, SolveInfo]:
        """Solve A x_c = b_c for the columns of ``rhs`` (n, k) from those of ``x0``.

        ``iterations`` counts vector iterations (k per block iteration while all are active).
        """
        b = np.ascontiguousarray(np.asarray(rhs, dtype=np.float64).T)
        x = np.ascontiguousarray(np.asarray(x0, dtype=np.float64).T)
        r = b - self._apply(x)
        target = self.rtol * _norms(b)
        active = _norms(r) > target
        iterations = 0
        z = r * self._inverse
        p = z.copy()
        rz = _dots(r, z)
        for _ in range(self.maxiter):
            if not active.any():
                break
            q = self._apply(p)
            pq = _dots(p, q)
            alpha = np.where(active & (pq != 0), rz / np.where(pq != 0, pq, 1.0), 0.0)[:, None]
            x += alpha * p
            r -= alpha * q
            iterations += int(active.sum())
            active &= _norms(r) > target
            np.multiply(r, self._inverse, out=z)
            rz_new = _dots(r, z)
            beta = np.where(rz != 0, rz_new / np.where(rz != 0, rz, 1.0), 0.0)[:, None]
            p *= beta
            p += z
            rz = rz_new
        # the true residual, not the recurrence's
        norms = _norms(b - self._apply(x))
        scale = np.where(target > 0, target / self.rtol, 1.0)
        residual = float(np.max(norms / scale)) if norms.size else 0.0
        converged = bool(np.isfinite(residual) and residual <= 10 * self.rtol)
        return np.ascontiguousarray(x.T), SolveInfo(iterations, residual, converged, False)


def _dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _norms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dots(a, a))
