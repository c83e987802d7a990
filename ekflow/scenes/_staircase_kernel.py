"""Compiled voxel traversal: where the segment from a fluid particle to a solid one enters the solid.

Amanatides & Woo (1987): from the voxel of x_i, step to the voxel whose face the segment
x_i + t δ (0 ≤ t ≤ 1) crosses first, until a solid voxel; that face is the pair's surface.
``tests/ekflow/test_staircase.py`` has a NumPy twin (dense sampling of the segment).
"""

from __future__ import annotations

import math

import numpy as np

from solver._jit import jit


def first_solid_crossing(start, delta, labels, origin, voxel_size, periodic):
    """(t, axis, label) of the first solid voxel along each segment start + t·delta.

    Parameters
    ----------
    start, delta
        (m, dim) segment starts (inside pore voxels) and vectors (to the solid particle).
    labels
        Voxel labels indexed [ix, iy(, iz)] (particle-axis order), 0 pore.
    origin
        (dim,) lower corner of voxel [0, 0(, 0)].
    voxel_size
        Voxel side.
    periodic
        (dim,) bool: axes that wrap; beyond the array along the others is solid.

    Returns
    -------
    t : (m,) the segment parameter of the entry face (inf where no solid voxel is reached)
    axis : (m,) the axis normal to that face
    label : (m,) the label of the voxel entered (-1 beyond a walled axis's end)
    """
    labels = np.ascontiguousarray(labels)
    shape = np.array(labels.shape, dtype=np.int64)
    return _first_solid_crossing(
        np.ascontiguousarray(start, dtype=np.float64), np.ascontiguousarray(delta, dtype=np.float64), labels.ravel().astype(np.int64),
        shape, np.asarray(origin, dtype=np.float64), float(voxel_size), np.asarray(periodic, dtype=np.bool_),
    )


@jit
def _first_solid_crossing(start, delta, labels, shape, origin, voxel_size, periodic):
    """The traversal on the C-ordered flat ``labels`` of ``shape``."""
    m, dim = start.shape
    t_hit = np.full(m, np.inf)
    axis_hit = np.zeros(m, dtype=np.int64)
    label_hit = np.zeros(m, dtype=np.int64)
    cell = np.zeros(dim, dtype=np.int64)
    step = np.zeros(dim, dtype=np.int64)
    t_max = np.zeros(dim)
    t_delta = np.zeros(dim)
    for p in range(m):
        for a in range(dim):
            cell[a] = int(math.floor((start[p, a] - origin[a]) / voxel_size))
            d = delta[p, a]
            if d > 0:
                step[a] = 1
                t_max[a] = (origin[a] + (cell[a] + 1) * voxel_size - start[p, a]) / d
                t_delta[a] = voxel_size / d
            elif d < 0:
                step[a] = -1
                t_max[a] = (origin[a] + cell[a] * voxel_size - start[p, a]) / d
                t_delta[a] = -voxel_size / d
            else:
                step[a] = 0
                t_max[a] = np.inf
                t_delta[a] = np.inf
        while True:
            a = 0
            for b in range(1, dim):
                if t_max[b] < t_max[a]:
                    a = b
            t = t_max[a]
            if t > 1.0:
                break
            cell[a] += step[a]
            inside = True
            flat = 0
            for b in range(dim):
                c = cell[b]
                if periodic[b]:
                    c = c % shape[b]
                elif c < 0 or c >= shape[b]:
                    inside = False
                flat = flat * shape[b] + c
            label = labels[flat] if inside else -1
            solid = label != 0
            if solid:
                t_hit[p], axis_hit[p], label_hit[p] = t, a, label
                break
            t_max[a] += t_delta[a]
    return t_hit, axis_hit, label_hit
