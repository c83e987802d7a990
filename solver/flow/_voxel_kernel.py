"""Compiled nearest-surface search of a voxel solid (:class:`solver.flow.surfaces.WallVoxels`).

For each point, the nearest voxel of the other phase within a window of voxels around the
point's own voxel, each voxel an axis-aligned square or cube: the distance to it, the nearest
point of it and the unit normal there. ``tests/solver/test_wall_voxels.py`` has a NumPy twin
(every voxel of the image, brute force).
"""

from __future__ import annotations

import math

import numpy as np

from solver._jit import jit


@jit
def nearest_voxel_surface(points, solid, shape, lower, voxel_size, periodic, window):
    """(distance, nearest, normal, found) of each point on the C-ordered flat ``solid`` of ``shape``.

    ``points`` (m, dim) lie in the box along the periodic axes (wrapped by the caller); along
    the other axes beyond the array is solid. ``distance`` is positive in the pore, negative in
    the solid, its size at most ``window`` voxels; ``nearest`` the nearest point of the nearest
    voxel of the other phase (the point itself where none lies within the window, ``found``
    False there); ``normal`` the unit vector from that point towards the pore side.
    """
    m, dim = points.shape
    distance = np.zeros(m)
    nearest = points.copy()
    normal = np.zeros((m, dim))
    found = np.zeros(m, dtype=np.bool_)
    cap = window * voxel_size
    cell = np.zeros(dim, dtype=np.int64)
    offset = np.zeros(dim, dtype=np.int64)
    best_cell = np.zeros(dim, dtype=np.int64)
    span = 2 * window + 1
    n_offsets = span**dim
    for p in range(m):
        for a in range(dim):
            cell[a] = int(math.floor((points[p, a] - lower[a]) / voxel_size))
        own_solid = _is_solid(cell, solid, shape, periodic)
        best = np.inf
        for k in range(n_offsets):
            rest = k
            for a in range(dim - 1, -1, -1):
                offset[a] = cell[a] + rest % span - window
                rest //= span
            if _is_solid(offset, solid, shape, periodic) == own_solid:
                continue
            gap2 = 0.0
            for a in range(dim):
                low = lower[a] + offset[a] * voxel_size
                q = min(max(points[p, a], low), low + voxel_size)
                gap2 += (points[p, a] - q) ** 2
            if gap2 < best:
                best = gap2
                for a in range(dim):
                    best_cell[a] = offset[a]
        gap = math.sqrt(best)  # inf where no voxel of the other phase lies in the window
        if gap >= cap:
            distance[p] = -cap if own_solid else cap
            normal[p, 0] = 1.0
            continue
        found[p] = True
        distance[p] = -gap if own_solid else gap
        for a in range(dim):
            low = lower[a] + best_cell[a] * voxel_size
            nearest[p, a] = min(max(points[p, a], low), low + voxel_size)
        if gap > 0.0:
            # from the nearest point towards the pore: away from a solid voxel, into a pore one
            sign = -1.0 if own_solid else 1.0
            for a in range(dim):
                normal[p, a] = sign * (points[p, a] - nearest[p, a]) / gap
        else:
            # on a face: along the axis where the point is farthest from that voxel's centre
            axis, far = 0, -1.0
            for a in range(dim):
                centre = lower[a] + (best_cell[a] + 0.5) * voxel_size
                if abs(points[p, a] - centre) > far:
                    axis, far = a, abs(points[p, a] - centre)
            centre = lower[axis] + (best_cell[axis] + 0.5) * voxel_size
            side = 1.0 if points[p, axis] >= centre else -1.0
            normal[p, axis] = -side if own_solid else side
    return distance, nearest, normal, found


@jit
def _is_solid(cell, solid, shape, periodic):
    """Whether voxel ``cell`` is solid; beyond the array along a non-periodic axis it is."""
    flat = 0
    for a in range(cell.shape[0]):
        c = cell[a]
        if periodic[a]:
            c = c % shape[a]
        elif c < 0 or c >= shape[a]:
            return True
        flat = flat * shape[a] + c
    return solid[flat]
