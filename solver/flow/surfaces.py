"""Wall surfaces that fluid particles move past in the Lagrangian frame.

A surface tells the frame, for any points, their signed distance to it (positive in the
fluid), their mirror images through it and the unit normal pointing into the fluid. The frame
needs the distances for the no-slip extrapolation of the moved fluid (β = 1 + d_j/d_i), the
images for the pressure mirrors of the wall particles behind it, and the normal to keep
shifting from pushing particles through it (:mod:`solver.flow.lagrangian`).

- :class:`WallPlane`: x[axis] = position, normal to a non-periodic axis of the box.
- :class:`WallCylinder`: the surface |x - c| = R with the fluid outside, a circle (the
  cylinder's cross-section) in 2D and a sphere in 3D, in a box that may be periodic along every
  axis (a periodic array of cylinders or spheres); distances and images use the minimum image
  of x - c, so that a cylinder or sphere near a periodic face is seen whole from both sides of
  it.
- :class:`WallBox`: an axis-aligned box (a rectangle in 2D) with the fluid outside, in a box
  that may be periodic along some axes; seen through the minimum image like the cylinder, so
  that a box across a periodic face is one solid (the corner blocks of ``ek_corners`` that
  join across the periodic boundary). Its distance, normal and image come from the nearest
  point of its surface, which at a convex corner is the corner itself: outside the corner the
  normal turns with the direction to it, so that the frame's wall layer
  (:func:`solver.flow.shifting.keep_off_surfaces`) moves a particle there radially, as off a
  cylinder of zero radius.
- :class:`WallVoxels`: the faces of the solid voxels of a voxel image (the staircase of
  :mod:`ekflow.scenes.voxels`), periodic along the periodic axes of the box and solid beyond
  the array along the others. Distance, normal and image come from the nearest point of the
  nearest solid voxel (of the nearest pore voxel, for points in the solid), each voxel a
  :class:`WallBox`: radial beyond the convex corners of the staircase. The search is local,
  within a window of voxels (:attr:`WallVoxels.reach`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from solver.box import Box
from solver.flow._voxel_kernel import nearest_voxel_surface


class WallSurface(Protocol):
    """What the Lagrangian frame asks of a wall surface; every method takes (N, dim) points."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance to the surface, positive on the fluid side."""

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """(N, dim) mirror images through the surface (a new array)."""

    def normal(self, points: np.ndarray) -> np.ndarray:
        """(N, dim) unit normal of the surface nearest to each point, pointing into the fluid."""


@dataclass(frozen=True)
class WallPlane:
    """A planar wall surface x[axis] = position, the fluid on the side where side·(x[axis] - position) > 0.

    Attributes
    ----------
    axis
        The wall-normal axis.
    position
        Where the surface crosses that axis.
    side
        +1 when the fluid lies above the surface along ``axis``, -1 when below.
    """

    axis: int
    position: float
    side: float

    def __post_init__(self) -> None:
        if self.side not in (1, -1):
            raise ValueError(f"wall plane: side must be +1 or -1, got {self.side!r}")

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of ``points`` (N, dim) to the surface, positive on the fluid side."""
        return self.side * (points[:, self.axis] - self.position)

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """``points`` mirrored through the surface (a new array)."""
        mirrored = np.array(points, dtype=np.float64, copy=True)
        mirrored[:, self.axis] = 2.0 * self.position - mirrored[:, self.axis]
        return mirrored

    def normal(self, points: np.ndarray) -> np.ndarray:
        """side·e_axis at every point, (N, dim)."""
        normal = np.zeros((points.shape[0], points.shape[1]))
        normal[:, self.axis] = self.side
        return normal


@dataclass(frozen=True)
class WallCylinder:
    """The surface |x - c| = R, the fluid outside it: a circular cylinder's in 2D, a sphere's in 3D.

    Attributes
    ----------
    center
        c, one entry per axis (two or three).
    radius
        R > 0.
    box
        The domain, for the minimum image of x - c along its periodic axes (None: no axis
        wraps); it needs as many axes as ``center``. R must stay below half of every periodic
        length, so that one image of the surface is the nearest everywhere near it.
    """

    center: tuple[float, ...]
    radius: float
    box: Box | None = None

    def __post_init__(self) -> None:
        center = tuple(float(v) for v in self.center)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", float(self.radius))
        if len(center) not in (2, 3):
            raise ValueError(f"wall cylinder: the center needs two coordinates (a circle, 2D) or three (a sphere, 3D), got {len(center)}")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"wall cylinder: radius must be finite and > 0, got {self.radius!r}")
        if self.box is not None:
            if self.box.dim != len(center):
                raise ValueError(f"wall cylinder: the box needs as many axes as the center ({len(center)}), got {self.box.dim}")
            lengths = self.box.lengths[np.asarray(self.box.periodic)]
            if np.any(2.0 * self.radius >= lengths):
                raise ValueError("wall cylinder: the diameter must be below every periodic length of the box")

    def _offset(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The minimum image of x - c, (N, dim), and its length r, (N,)."""
        offset = box_offset(points, np.asarray(self.center), self.box)
        return offset, np.sqrt((offset**2).sum(axis=1))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """r - R, positive in the fluid (outside)."""
        return self._offset(points)[1] - self.radius

    def normal(self, points: np.ndarray) -> np.ndarray:
        """n = (x - c)/r along the minimum image, outwards; e_x at the center itself, where every direction is as near."""
        offset, r = self._offset(points)
        normal = np.zeros_like(offset)
        normal[:, 0] = 1.0
        inside = r > 0
        normal[inside] = offset[inside] / r[inside, None]
        return normal

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """c + n (2R - r): the image at the same distance on the other side of the surface, wrapped into the box.

        The image of the image is the point itself (while r < 2R, so that 2R - r stays a
        distance along n): a point at distance d inside maps to distance d outside.
        """
        _, r = self._offset(points)
        image = np.asarray(self.center) + self.normal(points) * (2.0 * self.radius - r)[:, None]
        return image if self.box is None else self.box.wrap(image)


def box_offset(points: np.ndarray, center: np.ndarray, box: Box | None) -> np.ndarray:
    """x - c, (N, dim), along the minimum image of the periodic axes of ``box`` (None: no axis wraps)."""
    offset = np.asarray(points, dtype=np.float64) - center
    if box is not None:
        periodic, lengths = np.asarray(box.periodic), box.lengths
        offset[:, periodic] -= lengths[periodic] * np.round(offset[:, periodic] / lengths[periodic])
    return offset


def box_signed_distance(offset: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Distance of each ``offset`` to the surface of the box |y_a| ≤ w_a, positive outside, (N,)."""
    q = np.abs(offset) - half_width
    return np.sqrt((np.maximum(q, 0.0) ** 2).sum(axis=1)) + np.minimum(q.max(axis=1), 0.0)


def box_normal(offset: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Unit outward normal of the box surface at the point nearest to each ``offset``, (N, dim).

    Outside, the direction from the nearest point to y: a face's normal next to a face, the
    direction from a corner (or edge) beyond it. Inside (and on the surface), the normal of
    the nearest face: along the axis of the largest |y_a| - w_a, on the side of y (a point on
    that axis's centre plane goes to its +w_a face; between faces as near as each other the
    first axis wins).
    """
    normal = np.zeros_like(offset)
    outside = np.any(np.abs(offset) > half_width, axis=1)
    away = offset[outside] - np.clip(offset[outside], -half_width, half_width)
    normal[outside] = away / np.sqrt((away**2).sum(axis=1))[:, None]
    inside = np.flatnonzero(~outside)
    if inside.size:
        # inside or on the surface: the normal of the nearest face, pointing out of the box
        y = offset[inside]
        axis = np.argmax(np.abs(y) - half_width, axis=1)
        normal[inside, axis] = np.where(y[np.arange(inside.size), axis] < 0.0, -1.0, 1.0)
    return normal


@dataclass(frozen=True)
class WallBox:
    """An axis-aligned box's surface, |x_a - c_a| = w_a on its faces, the fluid outside it.

    Attributes
    ----------
    center
        c, one entry per axis.
    half_width
        w > 0, one entry per axis.
    box
        The domain, for the minimum image of x - c along its periodic axes (None: no axis
        wraps). The box must be narrower than every periodic length it lies along, 2 w_a <
        L_a, so that its copies do not touch and the minimum image sees the nearest one.
        Along a bounded axis the box may reach beyond the domain (a block fixed to a wall).
    """

    center: tuple[float, ...]
    half_width: tuple[float, ...]
    box: Box | None = None

    def __post_init__(self) -> None:
        center = tuple(float(v) for v in self.center)
        half_width = tuple(float(v) for v in self.half_width)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "half_width", half_width)
        if len(center) not in (2, 3) or len(half_width) != len(center):
            raise ValueError("wall box: center and half_width need one entry per axis (2 or 3 axes)")
        if not all(np.isfinite(w) and w > 0 for w in half_width):
            raise ValueError(f"wall box: every half width must be finite and > 0, got {half_width!r}")
        if self.box is not None:
            if self.box.dim != len(center):
                raise ValueError("wall box: the box needs as many axes as the center")
            periodic = np.asarray(self.box.periodic)
            if np.any(2.0 * np.asarray(half_width)[periodic] >= self.box.lengths[periodic]):
                raise ValueError("wall box: its width along a periodic axis must be below that axis's length")

    def _offset(self, points: np.ndarray) -> np.ndarray:
        return box_offset(points, np.asarray(self.center), self.box)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest point of the surface, positive in the fluid (outside)."""
        return box_signed_distance(self._offset(points), np.asarray(self.half_width))

    def normal(self, points: np.ndarray) -> np.ndarray:
        """Outward unit normal at the nearest surface point; beyond a corner, the direction from that corner."""
        return box_normal(self._offset(points), np.asarray(self.half_width))

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """x - 2 d n, d the signed distance, n the normal: the image through the nearest surface point, wrapped into the box.

        Inside (where the frame asks: the solid particles behind the surface) this is the
        mirror through the plane of the nearest face, which lands at the same distance outside
        that face, and its image is the point again. Outside, next to a face, likewise; beyond
        a corner it is the point through the corner, p - d n, which lies inside.
        """
        offset = self._offset(points)
        half_width = np.asarray(self.half_width)
        distance = box_signed_distance(offset, half_width)
        image = np.asarray(points, dtype=np.float64) - 2.0 * distance[:, None] * box_normal(offset, half_width)
        return image if self.box is None else self.box.wrap(image)


@dataclass(frozen=True, eq=False)
class WallVoxels:
    """The surface of a voxel solid: the faces between its solid and pore voxels, the fluid in the pore.

    Attributes
    ----------
    solid
        Bool array indexed [ix, iy(, iz)] (particle-axis order), True for a solid voxel.
    lower
        The lower corner of voxel [0, 0(, 0)], one entry per axis.
    voxel_size
        Side of a voxel.
    periodic
        Per axis: whether the array wraps (it then spans the box's length along that axis);
        along the other axes everything beyond the array is solid.
    reach
        The distances needed: the search looks at the voxels within ⌈reach / voxel_size⌉
        voxels of each point's own (the window, R = that many voxels), so distances below R
        are exact and larger ones are reported as R (in the pore; -R in the solid), with
        normal e_x and the point as its own image there.
    """

    solid: np.ndarray
    lower: tuple[float, ...]
    voxel_size: float
    periodic: tuple[bool, ...]
    reach: float

    def __post_init__(self) -> None:
        solid = np.ascontiguousarray(self.solid, dtype=np.bool_)
        solid.setflags(write=False)
        object.__setattr__(self, "solid", solid)
        object.__setattr__(self, "lower", tuple(float(v) for v in self.lower))
        object.__setattr__(self, "periodic", tuple(bool(v) for v in self.periodic))
        object.__setattr__(self, "voxel_size", float(self.voxel_size))
        object.__setattr__(self, "reach", float(self.reach))
        if solid.ndim not in (2, 3) or len(self.lower) != solid.ndim or len(self.periodic) != solid.ndim:
            raise ValueError("wall voxels: the solid needs 2 or 3 axes, and lower and periodic one entry per axis")
        if not (np.isfinite(self.voxel_size) and self.voxel_size > 0):
            raise ValueError(f"wall voxels: voxel_size must be finite and > 0, got {self.voxel_size!r}")
        if not (np.isfinite(self.reach) and self.reach > 0):
            raise ValueError(f"wall voxels: reach must be finite and > 0, got {self.reach!r}")

    @property
    def window(self) -> int:
        """Voxels searched on each side of a point's own voxel along every axis."""
        return max(1, math.ceil(self.reach / self.voxel_size - 1e-9))

    def _search(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        points = np.array(points, dtype=np.float64, copy=True, ndmin=2)
        if points.shape[1] != self.solid.ndim:
            raise ValueError(f"wall voxels: points need {self.solid.ndim} coordinates, got {points.shape[1]}")
        points = self._wrap(points)
        return nearest_voxel_surface(
            points, self.solid.ravel(), np.asarray(self.solid.shape, dtype=np.int64), np.asarray(self.lower), self.voxel_size,
            np.asarray(self.periodic), self.window,
        ) + (points,)

    def _wrap(self, points: np.ndarray) -> np.ndarray:
        """``points`` (modified) brought into the array's span along the periodic axes."""
        lower, periodic = np.asarray(self.lower), np.asarray(self.periodic)
        lengths = np.asarray(self.solid.shape) * self.voxel_size
        points[:, periodic] = lower[periodic] + np.mod(points[:, periodic] - lower[periodic], lengths[periodic])
        return points

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest solid voxel in the pore, minus that to the nearest pore voxel in the solid; capped at ± R."""
        return self._search(points)[0]

    def normal(self, points: np.ndarray) -> np.ndarray:
        """Unit normal into the pore at the nearest surface point: beyond a convex corner, the direction from that corner."""
        return self._search(points)[2]

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """2q - x through the nearest surface point q, wrapped along the periodic axes; the point itself beyond R."""
        _, nearest, _, found, wrapped = self._search(points)
        return self._wrap(np.where(found[:, None], 2.0 * nearest - wrapped, wrapped))
