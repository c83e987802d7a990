"""Compiled assembly of the flow operators from the stencil's pair weights.

For every fluid row i the pairs (i, j) of the neighbour list become matrix entries:

- velocity: a fluid j gives the entry (i, j) with its weights; a wall j adds β_ij times its
  weights to the diagonal only (:mod:`solver.flow.boundaries`) and β_ij w_ij u_w(j) to the
  walls' affine part, β_ij = min(β_max, 1 + D[j, s_j] / D[i, s_j]) from the table D of
  distances to the walls' sides and the side s_j of the wall particle (one side, D the
  distance to the nearest surface, where the walls name no sides);
- pressure: a fluid j gives (i, j); a wall j gives (i, s_j), s_j its mirror fluid particle,
  or drops out when there are no mirrors;

and minus the sum of a row's entries (its wall pairs scaled by β for the velocity) is its
diagonal, so that a constant field has a zero Laplacian and gradient. A pressure row that
couples to no other particle (a pore of one particle whose pairs all mirror back onto it)
would cancel to a zero row; it is the scaled identity instead, p = 0 there. Repeated columns (a
mirror that is also a neighbour; two periodic images of one particle) are summed.

One pass counts every row's distinct columns, a second writes them sorted (a row whose
neighbour columns are in order, every velocity row and most pressure rows, only has its
diagonal inserted): the only arrays allocated are the outputs, where a NumPy assembly (sorting 64-bit pair keys) held about five
times the pair count in temporaries at its peak. ``tests/solver/test_flow_assembly.py`` keeps
a NumPy twin.
"""

from __future__ import annotations

import numpy as np

from solver._jit import jit


@jit
def _row_entries(i, indptr, indices, laplacian, gradient, number, side_distance, wall_side, beta_max, source, pressure, columns, values, diagonal):
    """Unsorted entries of fluid row ``i`` into (columns, values); returns their count (diagonal last)."""
    dim = gradient.shape[1]
    m = 0
    diagonal[:] = 0.0
    coupling = 0.0
    weight = 0.0
    for k in range(indptr[i], indptr[i + 1]):
        j = indices[k]
        column, scale = number[j], 1.0
        if column < 0:
            if pressure:
                if source[j] < 0:
                    continue  # no mirrors: the wall pair drops out of the pressure operators
                column = number[source[j]]
            else:
                side = wall_side[j]
                scale = min(beta_max, 1.0 + side_distance[j, side] / side_distance[i, side])
        diagonal[0] -= scale * laplacian[k]
        for a in range(dim):
            diagonal[1 + a] -= scale * gradient[k, a]
        if column >= 0:
            columns[m] = column
            values[m, 0] = laplacian[k]
            for a in range(dim):
                values[m, 1 + a] = gradient[k, a]
            m += 1
            if column != number[i]:
                coupling += abs(laplacian[k])
        weight += abs(laplacian[k])
    if pressure and coupling <= 1e-12 * weight:
        # a pore of one particle, every pair mirrored back onto itself: its entries cancel to
        # rounding, a zero row that no smoother can invert; p = 0 there (nothing sees it)
        m = 0
        diagonal[:] = 0.0
        diagonal[0] = -max(weight, 1.0)
    columns[m] = number[i]
    values[m, :] = diagonal
    return m + 1


@jit
def _stable_order(m, columns, order):
    """``order[:m]``, the stable ascending order of ``columns[:m]``; returns ``order``.

    The neighbour lists are sorted within each row, so the entries before the diagonal (the
    last one) are mostly in order already (always for the velocity; for the pressure unless a
    wall pair's mirror column breaks it). The diagonal is then inserted after the columns not
    above its own, where a stable sort puts it; otherwise the entries are sorted.
    """
    for q in range(1, m - 1):
        if columns[q] < columns[q - 1]:
            return np.argsort(columns[:m], kind="mergesort")
    diagonal = columns[m - 1]
    place = m - 1
    while place > 0 and columns[place - 1] > diagonal:
        place -= 1
    for q in range(place):
        order[q] = q
    order[place] = m - 1
    for q in range(place, m - 1):
        order[q + 1] = q
    return order


@jit
def _merge_row(m, columns, values, out_indices, out_laplacian, out_gradient, start, order):
    """Write the m entries sorted by column, repeated columns summed, from ``start``; returns the count.

    With empty outputs only counts. ``order``: a buffer of at least m entries.
    """
    order = _stable_order(m, columns, order)
    write = out_indices.shape[0] > 0
    dim = out_gradient.shape[1]
    count = 0
    previous = -1
    for q in range(m):
        k = order[q]
        if columns[k] != previous:
            previous = columns[k]
            count += 1
            if write:
                out_indices[start + count - 1] = previous
                out_laplacian[start + count - 1] = 0.0
                out_gradient[start + count - 1, :] = 0.0
        if write:
            out_laplacian[start + count - 1] += values[k, 0]
            for a in range(dim):
                out_gradient[start + count - 1, a] += values[k, 1 + a]
    return count


@jit
def _assemble_field(indptr, indices, laplacian, gradient, number, fluid_rows, side_distance, wall_side, beta_max, source, pressure):
    n = fluid_rows.shape[0]
    dim = gradient.shape[1]
    longest = 1
    for i in fluid_rows:
        longest = max(longest, indptr[i + 1] - indptr[i] + 1)
    columns = np.empty(longest, dtype=np.int64)
    order = np.empty(longest, dtype=np.int64)
    values = np.empty((longest, dim + 1))
    diagonal = np.empty(dim + 1)
    out_indptr = np.zeros(n + 1, dtype=np.int32)
    out_indices, out_laplacian, out_gradient = np.empty(0, dtype=np.int32), np.empty(0), np.empty((0, dim))
    for r in range(n):
        m = _row_entries(fluid_rows[r], indptr, indices, laplacian, gradient, number, side_distance, wall_side, beta_max, source, pressure, columns, values, diagonal)
        out_indptr[r + 1] = out_indptr[r] + _merge_row(m, columns, values, out_indices, out_laplacian, out_gradient, 0, order)
    nnz = out_indptr[n]
    out_indices, out_laplacian, out_gradient = np.empty(nnz, dtype=np.int32), np.empty(nnz), np.empty((nnz, dim))
    for r in range(n):
        m = _row_entries(fluid_rows[r], indptr, indices, laplacian, gradient, number, side_distance, wall_side, beta_max, source, pressure, columns, values, diagonal)
        _merge_row(m, columns, values, out_indices, out_laplacian, out_gradient, out_indptr[r], order)
    return out_indptr, out_indices, out_laplacian, out_gradient


@jit
def assemble_pressure(indptr, indices, laplacian, gradient, number, fluid_rows, source):
    """CSR arrays (indptr, indices: int32; Laplacian (nnz,); gradient (nnz, dim)) of the pressure operators.

    ``number`` maps a particle to its fluid unknown (-1: wall), ``fluid_rows`` lists the fluid
    particles in unknown order, ``source`` is each wall particle's mirror (-1 everywhere: no
    mirrors, wall pairs drop out).
    """
    return _assemble_field(indptr, indices, laplacian, gradient, number, fluid_rows, np.ones((1, 1)), np.zeros(1, dtype=np.int64), 1.0, source, True)


@jit
def assemble_velocity(indptr, indices, laplacian, gradient, number, fluid_rows, side_distance, wall_side, beta_max):
    """CSR arrays of the velocity operators: wall pairs fold into the diagonal scaled by β_ij = min(β_max, 1 + D[j, s_j]/D[i, s_j])."""
    return _assemble_field(
        indptr, indices, laplacian, gradient, number, fluid_rows, side_distance, wall_side, beta_max, np.empty(0, dtype=np.int64), False
    )


@jit
def wall_parts(indptr, indices, laplacian, gradient, number, fluid_rows, side_distance, wall_side, beta_max, wall_velocity):
    """The walls' affine parts: (n, dim) Σ_wall β w u_w of the Laplacian, (dim, n, dim) [a][i, c] Σ_wall β Γ_a u_w,c of the gradient."""
    n, dim = fluid_rows.shape[0], gradient.shape[1]
    laplacian_part = np.zeros((n, dim))
    gradient_part = np.zeros((dim, n, dim))
    for r in range(n):
        i = fluid_rows[r]
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if number[j] >= 0:
                continue
            side = wall_side[j]
            beta = min(beta_max, 1.0 + side_distance[j, side] / side_distance[i, side])
            for c in range(dim):
                laplacian_part[r, c] += beta * laplacian[k] * wall_velocity[j, c]
                for a in range(dim):
                    gradient_part[a, r, c] += beta * gradient[k, a] * wall_velocity[j, c]
    return laplacian_part, gradient_part


@jit
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@jit
def strong_regions(indptr, indices, data, weak_link):
    """(number of regions, region of each row) of the graph of entries |a_ij| >= weak_link·|a_ii|.

    Union–find over the CSR entries, either direction joining (weak connectivity); regions
    are numbered in the order of their first row.
    """
    n = indptr.shape[0] - 1
    parent = np.arange(n)
    diagonal = np.zeros(n)
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                diagonal[i] = abs(data[k])
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if j != i and abs(data[k]) >= weak_link * diagonal[i]:
                a, b = _root(parent, i), _root(parent, j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    region = np.full(n, -1, dtype=np.int64)
    count = 0
    for i in range(n):
        r = _root(parent, i)
        if region[r] < 0:
            region[r] = count
            count += 1
        region[i] = region[r]
    return count, region


@jit
def largest_asymmetry(indptr, indices, data):
    """max |a_ij - a_ji| over a square CSR matrix with sorted column indices (a missing entry is 0)."""
    n = indptr.shape[0] - 1
    largest = 0.0
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            lo, hi = indptr[j], indptr[j + 1]
            while lo < hi:  # binary search for column i in row j
                mid = (lo + hi) // 2
                if indices[mid] < i:
                    lo = mid + 1
                else:
                    hi = mid
            transposed = data[lo] if lo < indptr[j + 1] and indices[lo] == i else 0.0
            largest = max(largest, abs(data[k] - transposed))
    return largest
