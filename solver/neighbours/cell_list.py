"""Fixed-radius neighbour search with a cell list, periodic along any axes of a :class:`Box`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.box import Box
from solver.neighbours import _kernels

#: Cells are at least ``cutoff / _REACH`` wide and the stencil spans ``±_REACH`` cells per
#: axis. Cells narrower than the cutoff test fewer far-away candidates (the stencil hugs the
#: search sphere more tightly); 2 is the measured sweet spot in 2D and 3D.
_REACH = 2

#: The grid never has more than this many cells per particle (plus a floor), so that a few
#: far-apart points with a tiny cutoff cannot allocate a huge empty grid.
_MAX_CELLS_PER_PARTICLE = 4
_MIN_CELL_BUDGET = 4096


@dataclass(frozen=True, eq=False)
class NeighbourList:
    """All pairs closer than ``cutoff``, as a CSR structure with one row per particle.

    Attributes
    ----------
    indptr
        int64 (N + 1,): row ``i`` is ``indptr[i]:indptr[i + 1]``.
    indices
        int64 (n_pairs,): the neighbours ``j`` of each row, ascending, never ``i`` itself.
    dx
        float64 (n_pairs, dim): ``x_i - x_j``, minimum image along periodic axes.
    r
        float64 (n_pairs,): ``|dx|``, with ``0 <= r < cutoff`` (coincident particles give 0).
    cutoff
        The search radius.
    """

    indptr: np.ndarray
    indices: np.ndarray
    dx: np.ndarray
    r: np.ndarray
    cutoff: float

    @property
    def n_particles(self) -> int:
        """Number of rows (particles)."""
        return int(self.indptr.shape[0] - 1)

    @property
    def n_pairs(self) -> int:
        """Number of stored (i, j) entries; each unordered pair appears twice."""
        return int(self.indices.shape[0])

    @property
    def dim(self) -> int:
        """Number of spatial axes."""
        return int(self.dx.shape[1])

    def row_of_pairs(self) -> np.ndarray:
        """The row ``i`` of every stored pair, int64 (n_pairs,)."""
        return np.repeat(np.arange(self.n_particles, dtype=np.int64), np.diff(self.indptr))


def find_neighbours(points: np.ndarray, cutoff: float, box: Box | None = None) -> NeighbourList:
    """Find every pair of particles with ``r < cutoff`` (coincident pairs included).

    Parameters
    ----------
    points
        Positions, shape (N, 2) or (N, 3), finite.
    cutoff
        Search radius, finite and > 0. Along periodic axes it must be below half the period,
        so that the minimum image of every pair is unique.
    box
        The domain. Points are wrapped into it along its periodic axes; along the other axes
        they may lie outside it. ``None`` means no periodicity.

    Returns
    -------
    NeighbourList
        Rows sorted by neighbour index; ``dx = x_i - x_j`` uses the minimum image.
    """
    points, cutoff = _validate(points, cutoff, box)
    n, dim = points.shape
    if box is not None and any(box.periodic):
        points = _wrap(points, box)
    lower, inv_size, n_cells, periodic, lengths = _grid(points, cutoff, box)

    cells = _kernels.cell_indices(points, lower, inv_size, n_cells)
    cell_start, order, sorted_cells, sorted_points = _kernels.sort_by_cell(
        points, cells, int(np.prod(n_cells))
    )
    grid = (sorted_points, sorted_cells, order, cell_start, n_cells, periodic, lengths)
    r2_limit = _squared_limit(cutoff)
    counts = _kernels.count_pairs(*grid, r2_limit, _REACH, dim)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    n_pairs = int(indptr[-1])
    max_count = int(counts.max()) if n else 0
    if n.bit_length() + max_count.bit_length() > 62:
        raise ValueError("points: too many particles or neighbours per particle for int64 keys")
    indices = np.empty(n_pairs, dtype=np.int64)
    dx = np.empty((n_pairs, dim), dtype=np.float64)
    r = np.empty(n_pairs, dtype=np.float64)
    mismatched = _kernels.fill_pairs(
        *grid, r2_limit, _REACH, counts, max_count, indptr, indices, dx, r
    )
    if mismatched:
        raise RuntimeError(f"neighbour search: {mismatched} rows changed length between passes")
    return NeighbourList(indptr=indptr, indices=indices, dx=dx, r=r, cutoff=cutoff)


def find_neighbours_of(points: np.ndarray, rows: np.ndarray, cutoff: float, box: Box | None = None) -> NeighbourList:
    """The neighbours of the particles ``rows`` alone: every ``j`` with ``r < cutoff`` of each.

    A list of ``len(rows)`` rows, in the order of ``rows``, with the conventions of
    :func:`find_neighbours` (ascending ``j``, never ``i`` itself, minimum image). For a few
    rows a k-d tree (scipy's ``cKDTree``) over the points answers without a cell list of
    every particle's pairs; periodic axes are the tree's ``boxsize``, the other axes get one
    wide enough never to wrap.
    """
    from scipy.spatial import cKDTree

    points, cutoff = _validate(points, cutoff, box)
    rows = np.asarray(rows, dtype=np.int64)
    periodic = np.zeros(points.shape[1], dtype=bool) if box is None else np.array(box.periodic)
    if periodic.any():
        points = _wrap(points, box)
    origin = points.min(axis=0) if points.shape[0] else np.zeros(points.shape[1])
    size = points.max(axis=0) - origin if points.shape[0] else np.zeros(points.shape[1])
    lengths = np.asarray(box.lengths, dtype=np.float64) if box is not None else size
    if box is not None:
        origin = np.where(periodic, np.asarray(box.lower), origin)
    boxsize = np.where(periodic, lengths, 2.0 * size + 2.0 * cutoff + 1.0)
    # the tree wants its points in [0, boxsize) along every axis
    shifted = np.minimum(points - origin, np.nextafter(boxsize, 0.0))
    found = cKDTree(shifted, boxsize=boxsize).query_ball_point(shifted[rows], cutoff, return_sorted=True)
    counts = np.array([len(j) for j in found], dtype=np.int64)
    indices = np.concatenate([np.asarray(j, dtype=np.int64) for j in found]) if rows.size else np.zeros(0, np.int64)
    owner = np.repeat(rows, counts)
    dx = points[owner] - points[indices]
    dx -= np.where(periodic, lengths, 0.0) * np.round(dx / np.where(periodic, lengths, 1.0))
    r = np.sqrt(np.einsum("ka,ka->k", dx, dx))
    keep = (indices != owner) & (r < cutoff)  # the tree's ball is closed, the convention open
    counts = np.bincount(np.repeat(np.arange(rows.size), counts)[keep], minlength=rows.size).astype(np.int64)
    indptr = np.zeros(rows.size + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return NeighbourList(indptr=indptr, indices=indices[keep], dx=np.ascontiguousarray(dx[keep]), r=r[keep], cutoff=cutoff)


def _squared_limit(cutoff: float) -> float:
    """The least float64 ``t`` with ``sqrt(t) >= cutoff``.

    ``sqrt`` is correctly rounded and monotone, so ``r2 < t`` holds exactly when
    ``sqrt(r2) < cutoff``: the kernels test squared distances and still honour ``r < cutoff``
    for the ``r`` they report.
    """
    t = cutoff * cutoff
    while math.sqrt(t) < cutoff:
        t = math.nextafter(t, math.inf)
    while t > 0.0 and math.sqrt(math.nextafter(t, 0.0)) >= cutoff:
        t = math.nextafter(t, 0.0)
    return t


def _validate(points: np.ndarray, cutoff: float, box: Box | None) -> tuple[np.ndarray, float]:
    try:
        array = np.asarray(points)
    except Exception:  # noqa: BLE001 - anything not array-like is the caller's error
        raise ValueError("points must be a real array of shape (N, 2) or (N, 3)") from None
    if array.dtype.kind not in "iuf" or array.ndim != 2 or array.shape[1] not in (2, 3):
        raise ValueError(
            f"points must be a real array of shape (N, 2) or (N, 3), got dtype {array.dtype} "
            f"and shape {array.shape}"
        )
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError("points must be finite (no nan or inf)")
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float, np.integer, np.floating)):
        raise ValueError(f"cutoff must be a finite number > 0, got {cutoff!r}")
    cutoff = float(cutoff)
    if not (math.isfinite(cutoff) and cutoff > 0.0):
        raise ValueError(f"cutoff must be a finite number > 0, got {cutoff!r}")
    if box is not None:
        if not isinstance(box, Box):
            raise ValueError(f"box must be a solver.box.Box or None, got {type(box).__name__}")
        if box.dim != array.shape[1]:
            raise ValueError(
                f"box must have the points' dimension {array.shape[1]}, got box.dim = {box.dim}"
            )
        periodic_lengths = [L for L, p in zip(box.lengths, box.periodic) if p]
        if periodic_lengths:
            limit = 0.5 * min(periodic_lengths)
            if cutoff >= limit:
                raise ValueError(
                    f"cutoff must be < half the shortest periodic box length ({limit:g}), "
                    f"got {cutoff:g}"
                )
    return array, cutoff


def _wrap(points: np.ndarray, box: Box) -> np.ndarray:
    wrapped = box.wrap(points)
    # np.mod can round a tiny negative offset up to exactly one period; that is the lower face.
    for axis, periodic in enumerate(box.periodic):
        if periodic:
            column = wrapped[:, axis]
            column[column >= box.upper[axis]] = box.lower[axis]
    return np.ascontiguousarray(wrapped)


def _grid(
    points: np.ndarray, cutoff: float, box: Box | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell grid padded to three axes: lower, 1 / size, counts, periodic flags, lengths."""
    dim = points.shape[1]
    lo, hi = _kernels.bounds(points)
    lo, hi = lo.tolist(), hi.tolist()
    periodic = [False] * dim
    if box is not None:
        periodic = list(box.periodic)
        for a in range(dim):
            if periodic[a]:
                lo[a], hi[a] = box.lower[a], box.upper[a]
            else:
                lo[a], hi[a] = min(lo[a], box.lower[a]), max(hi[a], box.upper[a])
    extent = [h - l for l, h in zip(lo, hi)]

    # Periodic axes need an integer number of cells per period, hence floor, not ceil.
    budget = max(_MIN_CELL_BUDGET, _MAX_CELLS_PER_PARTICLE * points.shape[0])
    scale = 1.0
    while True:
        counts = [max(1, math.floor(e * _REACH / (cutoff * scale))) for e in extent]
        if math.prod(counts) <= budget:
            break
        scale *= 1.5
    inv_size = [n / e if e > 0.0 else 0.0 for n, e in zip(counts, extent)]

    pad = 3 - dim
    return (
        np.array([0.0] * pad + lo, dtype=np.float64),
        np.array([0.0] * pad + inv_size, dtype=np.float64),
        np.array([1] * pad + counts, dtype=np.int64),
        np.array([0] * pad + [int(p) for p in periodic], dtype=np.int64),
        np.array([1.0] * pad + extent, dtype=np.float64),
    )
