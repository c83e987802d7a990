"""Boundaries of a transported species: layers of fixed particles behind plane surfaces.

Every particle that is not fluid belongs to one boundary surface, locally a plane: its
outward normal n_j (the fluid's outward normal, pointing from the fluid into the boundary)
and its depth d_j > 0 behind the surface. Seen from a fluid particle i across the pair
separation x_ij = x_i - x_j, the fluid particle's distance to that plane is

    d_i = n_j·(x_j - x_i) - d_j = -n_j·x_ij - d_j,

so a particle near a corner measures its distance to the surface of the boundary particle it
looks at, not to its own nearest wall (Morris, Fox & Zhu 1997 use one distance per particle,
which is the same on a single plane wall). The line from x_i to x_j crosses the surface at

    s_ij = x_i - d_i / (d_i + d_j) · x_ij,

where a fixed concentration is evaluated.

Kinds (see :mod:`solver.transport.pairs` for the flux of each):

- ``FIXED``: a reservoir, c = c_b on the surface.
- ``ZERO_FLUX``: an insulating wall, n·(u c - D∇c) = 0.
- ``REACTIVE``: first-order surface kinetics, -(1/Pe) ∂c/∂n = Da c (the flux into the
  surface is Da·c per unit area), with the Damköhler number Da of each particle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

FIXED, ZERO_FLUX, REACTIVE = 0, 1, 2
KIND_NAMES = {FIXED: "fixed", ZERO_FLUX: "zero_flux", REACTIVE: "reactive"}

#: c_b(points) -> values: the fixed concentration at surface points (m, dim) -> (m,).
SurfaceValue = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PairCrossings:
    """Where each (fluid i, boundary j) pair crosses its surface.

    Attributes
    ----------
    fluid_distance, boundary_distance
        (m,) distances of x_i and x_j to the crossed surface plane, along its normal.
    surface
        (m, dim) the crossing point.
    mirror
        (m,) the fluid particle at the mirror image of x_j through that plane, -1 where none.
    """

    fluid_distance: np.ndarray
    boundary_distance: np.ndarray
    surface: np.ndarray
    mirror: np.ndarray


#: (rows, columns, x_ij) -> the crossings of those pairs (see TransportBoundaries.pair_geometry).
PairGeometry = Callable[[np.ndarray, np.ndarray, np.ndarray], PairCrossings]


@dataclass(frozen=True)
class TransportBoundaries:
    """Which particles are fluid, and the surface, kind and data of every other particle.

    Attributes
    ----------
    points
        (N, dim) positions of every particle (the stencil's), used for the surface points
        s_ij where a fixed concentration is evaluated.
    fluid
        (N,) bool, True for fluid particles (the unknowns).
    kind
        (N,) int: ``FIXED``, ``ZERO_FLUX`` or ``REACTIVE`` for boundary particles (ignored
        for fluid ones).
    normal
        (N, dim) unit outward normal of the fluid at the surface of each boundary particle.
    depth
        (N,) distance d_j > 0 of each boundary particle behind its surface.
    value
        The fixed concentration c_b: a number, an (N,) array (each particle's surface
        value, the same at every crossing point of its pairs) or a callable of surface
        points; used by ``FIXED`` particles only.
    damkohler
        Da of each ``REACTIVE`` particle: a number or an (N,) array.
    mirror
        (N,) int: for each boundary particle the fluid particle at its mirror image through
        its surface, or None. Zero-flux walls use it for their ghost exchange (without it
        those pairs drop out); reactive walls need it.
    wall_velocity
        (N, dim) velocity of each boundary particle's surface (no-slip ghosts of the
        advection), or None for walls at rest.
    pair_geometry
        None: every boundary particle has one plane (``normal``, ``depth``, ``mirror``).
        Otherwise a function giving each pair's own crossing, distances and mirror
        (:class:`PairCrossings`): a staircase of voxels, where a particle at a corner faces
        fluid across two planes and an isolated solid particle across all of them.
    """

    points: np.ndarray
    fluid: np.ndarray
    kind: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    value: float | np.ndarray | SurfaceValue = 0.0
    damkohler: float | np.ndarray = 0.0
    mirror: np.ndarray | None = None
    wall_velocity: np.ndarray | None = None
    pair_geometry: PairGeometry | None = None

    def __post_init__(self) -> None:
        n = self.fluid.shape[0]
        if self.points.shape[0] != n or self.normal.shape != self.points.shape or self.depth.shape != (n,) or self.kind.shape != (n,):
            raise ValueError("transport boundaries: points, fluid, kind, normal and depth need one entry per particle")
        solid = ~self.fluid
        if not np.all(self.depth[solid] > 0):
            raise ValueError("transport boundaries: every boundary particle needs a depth > 0 behind its surface")
        if not np.all(np.isin(self.kind[solid], list(KIND_NAMES))):
            raise ValueError(f"transport boundaries: kinds must be among {sorted(KIND_NAMES)}")
        if self.mirror is not None and not np.all(self.fluid[self.mirror[solid]]):
            raise ValueError("transport boundaries: mirror must name a fluid particle for every boundary particle")

    def wall_velocity_of(self, columns: np.ndarray) -> np.ndarray:
        """u_w of the boundary particles ``columns``, (m, dim)."""
        if self.wall_velocity is None:
            return np.zeros((columns.shape[0], self.points.shape[1]))
        return np.asarray(self.wall_velocity, dtype=np.float64)[columns]

    def damkohler_of(self, columns: np.ndarray) -> np.ndarray:
        """Da of the boundary particles ``columns``."""
        return np.broadcast_to(np.asarray(self.damkohler, dtype=np.float64), self.fluid.shape)[columns]

    def value_at(self, columns: np.ndarray, surface_points: np.ndarray) -> np.ndarray:
        """c_b of boundary particles ``columns`` at the pairs' surface points (m, dim)."""
        if callable(self.value):
            return np.asarray(self.value(surface_points), dtype=np.float64).reshape(-1)
        return np.broadcast_to(np.asarray(self.value, dtype=np.float64), self.fluid.shape)[columns]


def box_boundaries(
    points: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    faces: dict[tuple[int, int], int],
    priority: tuple[tuple[int, int], ...] | None = None,
    mirror: np.ndarray | None = None,
    value: float | np.ndarray | SurfaceValue = 0.0,
    damkohler: float | np.ndarray = 0.0,
    wall_velocity: np.ndarray | None = None,
) -> TransportBoundaries:
    """Boundaries of the box [lower, upper] along its walled axes: one kind per face.

    Parameters
    ----------
    points
        (N, dim) particles; those inside the box along every walled axis are fluid.
    lower, upper
        The fluid box (only the walled axes, those named in ``faces``, are used).
    faces
        (axis, side) -> kind, side -1 for the lower face and +1 for the upper one.
    priority
        Order in which a particle beyond several faces (a corner) picks its face; default
        the order of ``faces``. The picked face gives its kind, normal and depth.
    mirror, value, damkohler, wall_velocity
        As in :class:`TransportBoundaries`.
    """
    points = np.asarray(points, dtype=np.float64)
    n, dim = points.shape
    order = tuple(faces) if priority is None else priority
    if set(order) != set(faces):
        raise ValueError("box_boundaries: priority must list every face once")
    kind = np.full(n, ZERO_FLUX, dtype=np.int64)
    normal = np.zeros((n, dim))
    depth = np.zeros(n)
    fluid = np.ones(n, dtype=bool)
    assigned = np.zeros(n, dtype=bool)
    for axis, side in order:
        beyond = points[:, axis] < lower[axis] if side < 0 else points[:, axis] > upper[axis]
        fluid &= ~beyond
        take = beyond & ~assigned
        kind[take] = faces[(axis, side)]
        normal[take, axis] = float(side)
        depth[take] = (lower[axis] - points[take, axis]) if side < 0 else (points[take, axis] - upper[axis])
        assigned |= take
    return TransportBoundaries(points, fluid, kind, normal, depth, value, damkohler, mirror, wall_velocity)
