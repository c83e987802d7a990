"""Solid bodies carved out of a particle lattice by signed distance functions.

A scene describes each solid surface by a signed distance function φ_k(x): the distance to
that surface, positive on the fluid side, negative inside the solid. The fluid is where every
φ_k is positive; the distance of any particle to the boundary is |min_k φ_k|, and a particle
belongs to the surface k that is nearest to it. Behind the surface, a solid particle at x is
mirrored to x - 2 φ(x) n(x), n = ∇φ the outward normal, and reads the fluid particle nearest
to that image (zero normal derivative of pressure, and of ψ on insulating surfaces).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from solver.box import Box

SignedDistance = Callable[[np.ndarray], np.ndarray]

#: Particles closer than this fraction of a spacing to a surface join the solid: on the
#: surface itself the wall extrapolation factor 1 + d_j/d_i would be infinite.
ON_SURFACE = 1e-6


@dataclass(frozen=True)
class SolidGeometry:
    """Particles split into fluid and solid, with their distances to the surfaces.

    Attributes
    ----------
    points
        (N, dim) all particles.
    fluid
        (N,) True for fluid particles.
    surface_distance
        (N,) > 0: fluid, distance to the nearest surface; solid, distance behind it.
    surface
        (N,) index k of the surface nearest to each particle.
    mirror
        (N,) the fluid particle at each solid particle's mirror image (itself for fluid).
    """

    points: np.ndarray
    fluid: np.ndarray
    surface_distance: np.ndarray
    surface: np.ndarray
    mirror: np.ndarray

    def near_fluid(self, reach: float) -> "SolidGeometry":
        """Fluid particles and the solid ones within ``reach`` of a surface (deeper ones see no fluid)."""
        keep = self.fluid | (self.surface_distance <= reach)
        renumber = np.full(keep.shape[0], -1, dtype=np.int64)
        renumber[keep] = np.arange(int(keep.sum()))
        return SolidGeometry(
            self.points[keep], self.fluid[keep], self.surface_distance[keep], self.surface[keep], renumber[self.mirror[keep]]
        )


def carve_solids(points: np.ndarray, box: Box, spacing: float, surfaces: Sequence[SignedDistance]) -> SolidGeometry:
    """Split ``points`` by the signed distance functions ``surfaces``; see the module docstring."""
    distances = np.stack([np.asarray(surface(points), dtype=np.float64) for surface in surfaces])
    nearest = np.argmin(distances, axis=0)
    signed = distances[nearest, np.arange(points.shape[0])]
    fluid = signed >= ON_SURFACE * spacing
    surface_distance = np.maximum(np.abs(signed), ON_SURFACE * spacing)
    solid = np.flatnonzero(~fluid)
    normal = _normals(points[solid], surfaces, nearest[solid], 1e-3 * spacing)
    image = points[solid] - 2.0 * signed[solid, None] * normal
    mirror = np.arange(points.shape[0])
    mirror[solid] = nearest_particles(points[fluid], image, box)[1]
    mirror[solid] = np.flatnonzero(fluid)[mirror[solid]]
    return SolidGeometry(points, fluid, surface_distance, nearest, mirror)


def _normals(points: np.ndarray, surfaces: Sequence[SignedDistance], which: np.ndarray, step: float) -> np.ndarray:
    """Unit ∇φ of each point's own surface, by central differences."""
    normal = np.zeros_like(points)
    for k, surface in enumerate(surfaces):
        mine = which == k
        if not mine.any():
            continue
        for axis in range(points.shape[1]):
            shift = np.zeros(points.shape[1])
            shift[axis] = step
            normal[mine, axis] = (surface(points[mine] + shift) - surface(points[mine] - shift)) / (2.0 * step)
    length = np.sqrt((normal**2).sum(axis=1))
    return normal / np.maximum(length, 1e-300)[:, None]


def nearest_particles(points: np.ndarray, queries: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
    """Distance to, and index of, the particle of ``points`` nearest to each query, periodic where ``box`` is."""
    from scipy.spatial import cKDTree  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    lower, lengths = np.asarray(box.lower), box.lengths
    both = np.vstack([points, queries])
    # cKDTree wraps every axis given a box size: a bounded axis gets one large enough never to wrap
    span = both.max(axis=0) - both.min(axis=0)
    origin = np.where(box.periodic, lower, both.min(axis=0))
    size = np.where(box.periodic, lengths, 4.0 * span + 1.0)

    def inside(values: np.ndarray) -> np.ndarray:
        shifted = values - origin
        return np.where(box.periodic, np.mod(shifted, size), shifted)

    tree = cKDTree(inside(points), boxsize=size)
    return tree.query(inside(queries))


def box_distance(centre: Sequence[float], half_width: Sequence[float], period: Sequence[float | None]) -> SignedDistance:
    """Signed distance to an axis-aligned rectangle (positive outside), periodic copies included."""
    centre, half_width = np.asarray(centre, dtype=np.float64), np.asarray(half_width, dtype=np.float64)

    def distance(points: np.ndarray) -> np.ndarray:
        offset = points - centre
        for axis, length in enumerate(period):
            if length is not None:
                offset[:, axis] -= length * np.round(offset[:, axis] / length)
        q = np.abs(offset) - half_width
        outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(axis=1))
        return outside + np.minimum(q.max(axis=1), 0.0)

    return distance


def disc_distance(centre: Sequence[float], radius: float, period: Sequence[float | None]) -> SignedDistance:
    """Signed distance to a disc (positive outside), periodic copies included."""
    centre = np.asarray(centre, dtype=np.float64)

    def distance(points: np.ndarray) -> np.ndarray:
        offset = points - centre
        for axis, length in enumerate(period):
            if length is not None:
                offset[:, axis] -= length * np.round(offset[:, axis] / length)
        return np.sqrt((offset**2).sum(axis=1)) - radius

    return distance


def half_plane_distance(axis: int, position: float, fluid_above: bool) -> SignedDistance:
    """Signed distance to the plane x_axis = position, positive on the fluid side."""
    sign = 1.0 if fluid_above else -1.0
    return lambda points: sign * (points[:, axis] - position)
