"""Initial guesses from earlier solutions of the same matrix (Fischer 1998).

A time-stepping solver solves A x = b once per step with a slowly changing b. Starting from
the previous solution leaves an initial residual of about Δt ‖db/dt‖; the best combination of
the last k solutions,

    x₀ = X c,  c = argmin ‖b - A X c‖,

removes the smooth part of the change as well (the span holds a k-1-th order extrapolation in
time, chosen by the residual rather than by a fixed formula, so it never does worse than the
previous solution and adapts where the solution oscillates from step to step). The images
A xᵢ come for free from the true-residual check of each solve, so a guess costs a k × k
least-squares problem and a few vector operations, no product with A.

P. F. Fischer, "Projection techniques for iterative solution of Ax = b with successive
right-hand sides", Comput. Methods Appl. Mech. Engrg. 163 (1998) 193-204.
"""

from __future__ import annotations

import numpy as np

#: Relative singular-value cutoff of the normal equations (the square of the basis's own
#: singular values: 1e-6 there): directions of the normalised basis that are numerically
#: dependent (a solution repeated at steady state) are dropped instead of amplified.
DEPENDENCE_CUTOFF = 1e-12


class SolutionHistory:
    """The last ``size`` solutions of A x = b and their images A x.

    The basis is held as the newest solution and the differences between consecutive ones:
    it spans the same space as the raw solutions, but its columns are far from parallel when
    the solution changes slowly, so the normal equations of the least-squares problem stay
    well conditioned.

    Parameters
    ----------
    size
        Number of solutions kept (≥ 1).
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"history size must be >= 1, got {size}")
        self.size = int(size)
        self._solutions: np.ndarray | None = None  # (size, n): newest, then differences
        self._images: np.ndarray | None = None
        self._count = 0
        self._next_difference = 1

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        """Forget every solution (the matrix changed)."""
        self._count = 0
        self._next_difference = 1

    def add(self, solution: np.ndarray, image: np.ndarray) -> None:
        """Keep ``solution`` and ``image`` = A @ solution as the newest pair."""
        n = solution.shape[0]
        if self._solutions is None or self._solutions.shape[1] != n:
            self._solutions, self._images = np.empty((self.size, n)), np.empty((self.size, n))
            self._count = 0
        if self._count and self.size > 1:
            slot = self._next_difference
            np.subtract(solution, self._solutions[0], out=self._solutions[slot])
            np.subtract(image, self._images[0], out=self._images[slot])
            self._next_difference = 1 + slot % (self.size - 1)
        self._solutions[0], self._images[0] = solution, image
        self._count = min(self._count + 1, self.size)

    def guess(self, rhs: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The combination x₀ of the kept solutions closest to ``rhs`` in residual, and ‖rhs - A x₀‖.

        None while nothing is kept.
        """
        if self._count == 0:
            return None
        solutions, images = self._solutions[: self._count], self._images[: self._count]
        scale = np.sqrt(np.einsum("ij,ij->i", images, images))
        scale[scale == 0.0] = 1.0
        gram = (images @ images.T) / np.outer(scale, scale)
        projection = (images @ rhs) / scale
        coefficients = np.linalg.lstsq(gram, projection, rcond=DEPENDENCE_CUTOFF)[0] / scale
        guess = coefficients @ solutions
        residual = rhs - coefficients @ images
        return guess, float(np.linalg.norm(residual))
