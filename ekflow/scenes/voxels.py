"""Particles of a voxel image: the solid is the union of the solid voxels, its surface their faces.

A labelled image (axes (y, x) in 2D, (z, y, x) in 3D; 0 pore, non-zero solid) of voxels of
side ``voxel_size`` becomes a lattice of ``refine`` particles per voxel along every axis, cell
centred: particle k along an axis sits at (k + 1/2) Δx, Δx = voxel_size / refine, inside voxel
⌊k / refine⌋. The geometry is the image exactly (the staircase of voxel-based lattice-Boltzmann
and FFT solvers): a particle is fluid when its voxel is pore, and its distance to the surface
is the Euclidean distance to the nearest voxel of the other phase, taken as a square or cube.
A solid particle is mirrored through its nearest surface point q (on the nearest pore voxel)
to 2q - x, and reads the fluid particle nearest to that image, as
:func:`ekflow.scenes.solids.carve_solids` does for smooth surfaces.

Axes are periodic unless walled: a walled axis gets solid voxels (label 1, carbon) padded on
both ends, deep enough to fill the kernel support behind the faces.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ekflow.scenes._staircase_kernel import first_solid_crossing
from ekflow.scenes.solids import ON_SURFACE, nearest_particles
from solver.box import Box
from solver.transport.boundaries import PairCrossings, PairGeometry

#: Label of the carbon padded on walled axes.
CARBON = 1


@dataclass(frozen=True)
class VoxelGeometry:
    """Particles of a voxel image, split into fluid and solid near the surface.

    Attributes
    ----------
    points
        (N, dim) particle positions, columns x, y, (z): fluid particles and the solid ones
        within the kernel reach of the surface.
    fluid
        (N,) True for fluid particles.
    surface_distance
        (N,) > 0: fluid, distance to the nearest solid voxel (capped above the reach); solid,
        distance to the nearest pore voxel.
    label
        (N,) the image label of each particle's voxel (0 fluid; padding is :data:`CARBON`).
    mirror
        (N,) the fluid particle at each solid particle's mirror image (itself for fluid).
    box
        The domain: [0, n_a voxel_size) along periodic axes, with the padding on walled ones.
    spacing
        Particle spacing Δx.
    voxel_size
        Side of a voxel.
    padded
        The labels with the walled axes' padding, indexed [ix, iy(, iz)] (particle-axis
        order); voxel [0, 0(, 0)] has its lower corner at ``box.lower``.
    reach
        The kernel support radius the particles were kept for.
    """

    points: np.ndarray
    fluid: np.ndarray
    surface_distance: np.ndarray
    label: np.ndarray
    mirror: np.ndarray
    box: Box
    spacing: float
    voxel_size: float
    padded: np.ndarray
    reach: float

    @property
    def volume(self) -> np.ndarray:
        """(N,) particle volumes Δx^dim."""
        return np.full(self.points.shape[0], self.spacing ** self.points.shape[1])

    @property
    def walled(self) -> tuple[bool, ...]:
        """Per particle axis: bounded by padded solid."""
        return tuple(not p for p in self.box.periodic)

    def voxel_of(self, points: np.ndarray) -> np.ndarray:
        """(m, dim) index of the padded voxel of each point."""
        return np.floor((points - np.asarray(self.box.lower)) / self.voxel_size).astype(np.int64)


def voxel_geometry(labels: np.ndarray, refine: int, voxel_size: float, walled: tuple[bool, ...], reach: float) -> VoxelGeometry:
    """The particles of the image ``labels``; see the module docstring.

    Parameters
    ----------
    labels
        Integer image, axes (y, x) or (z, y, x); 0 pore.
    refine
        Particles per voxel along each axis, >= 1.
    voxel_size
        Side of a voxel (units L).
    walled
        Per particle axis (x, y, z order): True for an axis bounded by padded solid.
    reach
        The kernel support radius: solid particles deeper than this are left out.
    """
    if refine < 1:
        raise ValueError(f"refine must be >= 1, got {refine}")
    image = np.transpose(np.asarray(labels))  # index [ix, iy, (iz)]: axis a is particle axis a
    dim = image.ndim
    spacing = voxel_size / refine
    pad = math.ceil(reach / voxel_size) + 1
    padding = [(pad, pad) if wall else (0, 0) for wall in walled]
    padded = np.pad(image, padding, constant_values=CARBON)
    shift = np.array([p[0] for p in padding])
    counts = np.array(image.shape)
    ranges = [np.arange(-shift[a] * refine, (counts[a] + shift[a]) * refine) for a in range(dim)]
    index = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, dim)
    points = (index + 0.5) * spacing
    voxel = np.floor_divide(index, refine)
    label = padded[tuple((voxel + shift).T)].astype(np.int64)
    fluid = label == 0
    window = math.ceil(reach / voxel_size)
    distance, _ = _distance_to_other_phase(points, voxel, fluid, padded, shift, walled, voxel_size, window)
    keep = fluid | (distance <= reach)
    lower = tuple(-float(s) * voxel_size for s in shift)
    upper = tuple(float(n + s) * voxel_size for n, s in zip(counts, shift))
    box = Box(lower, upper, tuple(not wall for wall in walled))
    return _phases(points[keep], padded, box, spacing, voxel_size, reach)


def relabel(geometry: VoxelGeometry, labels: np.ndarray) -> VoxelGeometry:
    """The same particles on a new image of the same shape (deposits grown, say): phases, distances and mirrors anew.

    Only the particles near a voxel whose label changed are looked at again: a particle's
    phase, surface distance and nearest surface point depend on the voxels within the reach,
    and a solid particle's mirror (the fluid particle nearest to its image through that
    point, at most twice the reach away) on the phases within twice the reach; the others
    keep theirs.
    """
    image = np.transpose(np.asarray(labels))
    walled = geometry.walled
    pad = [(geometry.padded.shape[a] - image.shape[a]) // 2 if walled[a] else 0 for a in range(image.ndim)]
    if any(geometry.padded.shape[a] - 2 * pad[a] != image.shape[a] for a in range(image.ndim)):
        raise ValueError(f"relabel: the image must keep its shape {geometry.padded.shape}, got {image.shape} (particle-axis order)")
    padded = geometry.padded.copy()
    padded[tuple(slice(s, s + n) for s, n in zip(pad, image.shape))] = image
    changed = padded != geometry.padded
    if not changed.any():
        return geometry
    window = math.ceil(geometry.reach / geometry.voxel_size)
    modes = ["constant" if wall else "wrap" for wall in walled]
    from scipy import ndimage  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    # the particles whose phases or mirror may change: within 2 window + 1 voxels of a change
    near = ndimage.maximum_filter(changed, size=2 * (2 * window + 1) + 1, mode=modes)
    # a fluid particle within 2 window + 1 voxels of an affected particle's image (itself at
    # most 2 window from the particle) lies within 4 window + 2 of the particle
    candidates = ndimage.maximum_filter(near, size=2 * (4 * window + 2) + 1, mode=modes)
    stored = tuple(geometry.voxel_of(geometry.points).T)
    affected, around = np.flatnonzero(near[stored]), candidates[stored]
    part = _phases(geometry.points[affected], padded, geometry.box, geometry.spacing, geometry.voxel_size, geometry.reach, mirrors=False)
    fluid, surface_distance, label = geometry.fluid.copy(), geometry.surface_distance.copy(), geometry.label.copy()
    fluid[affected], surface_distance[affected], label[affected] = part.fluid, part.surface_distance, part.label
    mirror = geometry.mirror.copy()
    solid = affected[~part.fluid]
    mirror[affected[part.fluid]] = affected[part.fluid]
    if solid.size:
        # the candidates (the fluid around the affected particles) hold the mirror of each
        pool = np.flatnonzero(fluid & around)
        images = part.image_points
        gap = np.full(solid.size, np.inf)
        if pool.size:
            gap, nearest = nearest_particles(geometry.points[pool], images, geometry.box)
            mirror[solid] = pool[nearest]
        # an image far from any candidate (a buried particle is its own image) looks among all
        far = gap > (2 * window + 1) * geometry.voxel_size
        if far.any():
            everywhere = np.flatnonzero(fluid)
            mirror[solid[far]] = everywhere[nearest_particles(geometry.points[everywhere], images[far], geometry.box)[1]]
    return VoxelGeometry(geometry.points, fluid, surface_distance, label, mirror, geometry.box, geometry.spacing, geometry.voxel_size, padded, geometry.reach)


@dataclass(frozen=True)
class _Phases:
    fluid: np.ndarray
    surface_distance: np.ndarray
    label: np.ndarray
    image_points: np.ndarray  # of each solid particle through its nearest surface point


def _phases(points: np.ndarray, padded: np.ndarray, box: Box, spacing: float, voxel_size: float, reach: float, mirrors: bool = True):
    """Fluid, surface distances and mirrors of ``points`` on the padded image (``mirrors`` False: a :class:`_Phases` without them)."""
    walled = tuple(not p for p in box.periodic)
    shift = np.array([round(-lower / voxel_size) for lower in box.lower])
    voxel = np.floor(points / voxel_size).astype(np.int64)
    label = padded[tuple((voxel + shift).T)].astype(np.int64)
    fluid = label == 0
    window = math.ceil(reach / voxel_size)
    distance, nearest_point = _distance_to_other_phase(points, voxel, fluid, padded, shift, walled, voxel_size, window)
    cap = reach + spacing
    surface_distance = np.maximum(np.minimum(distance, cap), ON_SURFACE * spacing)
    solid = np.flatnonzero(~fluid)
    # a solid particle deeper than the reach (a relabelled image buries some) sees no fluid;
    # it still names one, the nearest to itself, as every wall particle must
    image_points = np.where(np.isfinite(distance[solid])[:, None], 2.0 * nearest_point[solid] - points[solid], points[solid])
    if not mirrors:
        return _Phases(fluid, surface_distance, label, image_points)
    mirror = np.arange(points.shape[0])
    if solid.size:
        fluid_index = np.flatnonzero(fluid)
        mirror[solid] = fluid_index[nearest_particles(points[fluid], image_points, box)[1]]
    return VoxelGeometry(points, fluid, surface_distance, label, mirror, box, float(spacing), float(voxel_size), padded, float(reach))


def _distance_to_other_phase(
    points: np.ndarray,
    voxel: np.ndarray,
    fluid: np.ndarray,
    padded: np.ndarray,
    shift: np.ndarray,
    walled: tuple[bool, ...],
    voxel_size: float,
    window: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each particle to the nearest voxel of the other phase within ``window`` voxels, and that nearest point.

    A voxel ``window`` + 1 away along an axis is at least ``window`` voxels away, past the reach.
    """
    n, dim = points.shape
    best = np.full(n, np.inf)
    nearest = points.copy()
    size = np.array(padded.shape)
    for offset in itertools.product(range(-window, window + 1), repeat=dim):
        neighbour = voxel + np.asarray(offset)
        stored = neighbour + shift
        inside = np.ones(n, dtype=bool)
        for a in range(dim):
            if walled[a]:
                inside &= (stored[:, a] >= 0) & (stored[:, a] < size[a])
            else:
                stored[:, a] = np.mod(stored[:, a], size[a])
        # outside the padding is solid as the padding is
        other_solid = np.ones(n, dtype=bool)
        other_solid[inside] = padded[tuple(stored[inside].T)] != 0
        candidate = np.flatnonzero(other_solid == fluid)
        if candidate.size == 0:
            continue
        low = neighbour[candidate] * voxel_size
        closest = np.clip(points[candidate], low, low + voxel_size)
        gap = np.sqrt(((points[candidate] - closest) ** 2).sum(axis=1))
        better = gap < best[candidate]
        chosen = candidate[better]
        best[chosen] = gap[better]
        nearest[chosen] = closest[better]
    return best, nearest


def specific_surface(labels: np.ndarray, voxel_size: float, walled_image_axes: tuple[bool, ...]) -> float:
    """Pore-solid face area per unit volume of the image (units 1/L), walls of walled axes included."""
    pore = np.asarray(labels) == 0
    faces = 0
    for axis in range(pore.ndim):
        if walled_image_axes[axis]:
            padded = np.pad(pore, [(1, 1) if a == axis else (0, 0) for a in range(pore.ndim)], constant_values=False)
            faces += int(np.count_nonzero(np.diff(padded.astype(np.int8), axis=axis)))
        else:
            faces += int(np.count_nonzero(pore != np.roll(pore, 1, axis=axis)))
    return faces * voxel_size ** (pore.ndim - 1) / (pore.size * voxel_size**pore.ndim)


def staircase_crossings(geometry: VoxelGeometry) -> PairGeometry:
    """The transport's pair geometry on the image's staircase (:class:`solver.transport.TransportBoundaries`).

    Each (fluid i, solid j) pair crosses the face where the segment from x_i to x_j first
    enters a solid voxel (:func:`ekflow.scenes._staircase_kernel.first_solid_crossing`); the
    distances are those of x_i and x_j to that face's plane, and the mirror is the fluid
    particle at x_j reflected through it (-1 where that is solid: a corner).
    """
    points, spacing = geometry.points, geometry.spacing
    lower = np.asarray(geometry.box.lower)
    periodic = np.asarray(geometry.box.periodic)
    refine = round(geometry.voxel_size / spacing)
    counts = np.array(geometry.padded.shape) * refine
    lattice = np.full(tuple(counts), -1, dtype=np.int64)
    where = np.floor((points - lower) / spacing).astype(np.int64)
    lattice[tuple(where.T)] = np.arange(points.shape[0])

    def crossings(rows: np.ndarray, columns: np.ndarray, dx: np.ndarray) -> PairCrossings:
        start, delta = points[rows], -np.asarray(dx)
        t, axis, _ = first_solid_crossing(start, delta, geometry.padded, lower, geometry.voxel_size, periodic)
        if not np.all(np.isfinite(t)):
            raise ValueError("staircase: a pair from a fluid to a solid particle crosses no solid voxel")
        pick = np.arange(rows.shape[0])
        normal_extent = np.abs(delta[pick, axis])
        surface = start + t[:, None] * delta
        image = start + delta
        image[pick, axis] = 2.0 * surface[pick, axis] - image[pick, axis]
        cell = np.floor((image - lower) / spacing).astype(np.int64)
        inside = np.ones(rows.shape[0], dtype=bool)
        for a in range(cell.shape[1]):
            if periodic[a]:
                cell[:, a] %= counts[a]
            else:
                inside &= (cell[:, a] >= 0) & (cell[:, a] < counts[a])
        mirror = np.full(rows.shape[0], -1, dtype=np.int64)
        mirror[inside] = lattice[tuple(cell[inside].T)]
        mirror[mirror >= 0] = np.where(geometry.fluid[mirror[mirror >= 0]], mirror[mirror >= 0], -1)
        return PairCrossings(t * normal_extent, (1.0 - t) * normal_extent, surface, mirror)

    return crossings
