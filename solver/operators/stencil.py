"""The particles' SPH stencil: neighbour lists, volumes and kernel gradients of every pair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.box import Box
from solver.kernels import DEFAULT_KERNEL, KERNELS, Kernel
from solver.neighbours import NeighbourList, find_neighbours, find_neighbours_of


@dataclass(frozen=True)
class Stencil:
    """Everything the operators need about the particles, computed once per configuration.

    Attributes
    ----------
    neighbours
        Neighbour lists within the kernel support (the particle itself excluded).
    volume
        Particle volumes V_j, shape (N,).
    grad_w
        ∇_i W(x_ij, h) for every pair, shape (n_pairs, dim).
    kernel, h
        The kernel and its smoothing length.
    points, box
        The positions and the domain the neighbours were found in (None for a stencil built
        from its pairs alone); :meth:`widened` searches them again.
    reach
        (N,) the support of each row in units of the kernel's (1 but in :meth:`widened`
        rows), or None where every row has the kernel's support.
    """

    neighbours: NeighbourList
    volume: np.ndarray
    grad_w: np.ndarray
    kernel: Kernel
    h: float
    points: np.ndarray | None = None
    box: Box | None = None
    reach: np.ndarray | None = None

    @classmethod
    def build(
        cls,
        points: np.ndarray,
        volume: np.ndarray,
        box: Box | None,
        h: float,
        kernel: str | Kernel = DEFAULT_KERNEL,
    ) -> "Stencil":
        """Find the neighbours of ``points`` and evaluate the kernel gradient on every pair.

        Parameters
        ----------
        points
            Particle positions (N, dim).
        volume
            Particle volumes (N,).
        box
            The domain (periodic axes), or None for an unbounded cloud.
        h
            Smoothing length; the support radius is ``kernel.support * h``.
        kernel
            A registered kernel name or a :class:`Kernel`.
        """
        kernel = KERNELS[kernel] if isinstance(kernel, str) else kernel
        points = np.ascontiguousarray(points, dtype=np.float64)
        volume = np.ascontiguousarray(volume, dtype=np.float64)
        if volume.shape != (points.shape[0],):
            raise ValueError(f"volume must have one entry per particle ({points.shape[0]}), got shape {volume.shape}")
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"h must be a finite positive number, got {h!r}")
        neighbours = find_neighbours(points, kernel.cutoff(h), box)
        grad_w = kernel.gradient(neighbours.dx, neighbours.r, h)
        return cls(neighbours, volume, grad_w, kernel, float(h), points, box)

    def widened(self, rows: np.ndarray, reach: float) -> "Stencil | None":
        """This stencil with ``rows`` listing every particle within ``reach`` times the support.

        The other rows, and the kernel gradient ``grad_w`` (zero beyond the kernel's own
        support), are as they were, so every operator's pair weight on the added pairs starts
        at zero; the added pairs exist for the corrected Laplacian's positive rows
        (:class:`solver.operators.CorrectedOperators`), which need more neighbours than
        some particles of a disordered set have. A widened row's ``j`` need not list ``i``, and
        the neighbour list's ``cutoff`` is the widest search's.

        Returns None where the wider search is not possible: no positions kept, or a reach
        beyond half a periodic length.
        """
        rows = np.unique(np.asarray(rows, dtype=np.int64))
        if self.points is None or rows.size == 0:
            return None
        try:
            wide = find_neighbours_of(self.points, rows, reach * self.kernel.cutoff(self.h), self.box)
        except ValueError:  # the wider radius exceeds half a periodic length
            return None
        old, n = self.neighbours, self.n_particles
        counts = np.diff(old.indptr)
        counts[rows] = np.diff(wide.indptr)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        taken = widened_pairs(indptr, rows)
        kept = ~widened_pairs(old.indptr, rows)

        def merged(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            out = np.empty((taken.size,) + a.shape[1:], dtype=a.dtype)
            out[~taken], out[taken] = a[kept], b
            return out

        neighbours = NeighbourList(
            indptr=indptr, indices=merged(old.indices, wide.indices), dx=merged(old.dx, wide.dx), r=merged(old.r, wide.r),
            cutoff=max(old.cutoff, wide.cutoff),
        )
        grad_w = merged(self.grad_w, self.kernel.gradient(wide.dx, wide.r, self.h))
        scale = np.ones(n) if self.reach is None else self.reach.copy()
        scale[rows] = reach
        return Stencil(neighbours, self.volume, grad_w, self.kernel, self.h, self.points, self.box, scale)

    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return self.neighbours.n_particles

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return self.neighbours.dim

    @property
    def mean_neighbours(self) -> float:
        """Mean number of neighbours per particle."""
        return self.neighbours.n_pairs / max(self.n_particles, 1)


def widened_pairs(indptr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(n_pairs,) bool: the pairs of ``rows`` in a neighbour list with row pointers ``indptr``."""
    mask = np.zeros(indptr.shape[0] - 1, dtype=bool)
    mask[rows] = True
    return np.repeat(mask, np.diff(indptr))
