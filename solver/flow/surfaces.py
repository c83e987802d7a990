"""Wall surfaces that fluid particles move past in the Lagrangian frame.

A surface tells the frame, for any points, their signed distance to it (positive in the
fluid), their mirror images through it and the unit normal pointing into the fluid. The frame
needs the distances for the no-slip extrapolation of the moved fluid (β = 1 + d_j/d_i), the
images for the pressure mirrors of the wall particles behind it, and the normal to keep
shifting from pushing particles through it (:mod:`solver.flow.lagrangian`).

- :class:`WallPlane`: x[axis] = position, normal to a non-periodic axis of the box.
- :class:`WallCylinder`: the circle |x - c| = R in 2D with the fluid outside, in a box that
  may be periodic along every axis (a periodic array of cylinders); distances and images use
  the minimum image of x - c, so that a cylinder near a periodic face is seen whole from both
  sides of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from solver.box import Box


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
    """A circular cylinder's surface |x - c| = R in 2D, the fluid outside it.

    Attributes
    ----------
    center
        c, one entry per axis (two).
    radius
        R > 0.
    box
        The domain, for the minimum image of x - c along its periodic axes (None: no axis
        wraps). R must stay below half of every periodic length, so that one image of the
        cylinder is the nearest everywhere near it.
    """

    center: tuple[float, ...]
    radius: float
    box: Box | None = None

    def __post_init__(self) -> None:
        center = tuple(float(v) for v in self.center)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", float(self.radius))
        if len(center) != 2:
            raise ValueError(f"wall cylinder: the center needs two coordinates (2D), got {len(center)}")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"wall cylinder: radius must be finite and > 0, got {self.radius!r}")
        if self.box is not None:
            if self.box.dim != 2:
                raise ValueError("wall cylinder: the box must be 2D")
            lengths = self.box.lengths[np.asarray(self.box.periodic)]
            if np.any(2.0 * self.radius >= lengths):
                raise ValueError("wall cylinder: the diameter must be below every periodic length of the box")

    def _offset(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The minimum image of x - c, (N, 2), and its length r, (N,)."""
        offset = np.asarray(points, dtype=np.float64) - np.asarray(self.center)
        if self.box is not None:
            periodic, lengths = np.asarray(self.box.periodic), self.box.lengths
            offset[:, periodic] -= lengths[periodic] * np.round(offset[:, periodic] / lengths[periodic])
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
