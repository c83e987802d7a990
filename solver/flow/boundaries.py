"""No-slip walls of fixed particles (Morris et al. 1997; Holmes et al. 2011).

A wall particle j seen from a fluid particle i carries the velocity extrapolated linearly
through the wall surface, u_j - u_w = -(d_j/d_i)(u_i - u_w), d the distances to the surface,
so that the velocity difference across the pair is

    u_i - u_j = β_ij (u_i - u_w),   β_ij = min(β_max, 1 + d_j / d_i)

(Morris et al. 1997). Where the walls have several sides (the planes of a cavity), d_i is
the fluid particle's distance to the side that the wall particle j lies behind
(``side_distance``, ``wall_side``), not to the side nearest to i: next to a corner the nearest
side is the other one, and the extrapolation through it overstates the pull of a moving side
on the fluid beside a side at rest (a fluid particle 0.5 dx from the cavity's side wall and
2 dx below its lid gives the lid's first wall layer β = 2 instead of 1.25). Without sides,
d_i is the distance to the nearest surface. The cap is there for fluid particles that come
much closer to the wall than a spacing (β → ∞ as d_i → 0). A cap as low as β_max = 1.5 would also cap the exact
extrapolation of ordinary pairs: on a cell-centred lattice the nearest pair already has β = 2. Measured on
start-up Poiseuille flow (nx = 20 → 40, corrected operators, steady state): β_max = 1.5 gives
4.9 % → 2.4 % (first order), no cap 0.34 % → 0.086 % (second order). So the default here is
no cap; the scenes with curved or cornered solids set 3. Written as
u_j = u_w - β_ij (u_i - u_w), the same β would double-count the fluid particle's own value; measured on start-up Poiseuille flow, that form converges at
first order only. In a pair operator the wall pair contributes w_ij (u_j - u_i) = w_ij β_ij
(u_w - u_i): its weight, scaled by β_ij, against the wall velocity. In an implicit matrix
this changes row i's diagonal and right-hand side only, and needs no analytic description of
the boundary.

Pressure (and the projection's φ) has a zero normal derivative at walls. A wall particle
copies the pressure of its mirror image across the surface, the fluid particle
``pressure_source[j]``, so that tangential variations are seen and only the normal derivative
vanishes. Without mirrors a wall particle copies p_i of the particle looking at it: the wall
pairs drop out, which turns every tangential pressure variation next to a wall into a spurious
normal gradient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Walls:
    """Which particles are walls, how far every particle is from the wall surface, and how walls move.

    Attributes
    ----------
    fluid
        (N,) bool: True for fluid particles, False for wall particles.
    wall_distance
        (N,) distance of each particle to the wall surface nearest to it (fluid: inside the
        flow; wall: behind the surface), > 0.
    wall_velocity
        (N, dim) velocity of the wall surface each wall particle belongs to (ignored for fluid).
    pressure_source
        (N,) int: for each wall particle the fluid particle at its mirror image (ignored for
        fluid particles), or None to let wall pairs drop out of the pressure operators.
    beta_max
        Cap of the extrapolation factor β (default none, see above).
    side_distance
        (N, n_sides) distance of each particle to each side of the walls (fluid: in front of
        it; wall: behind it, > 0 for the side the particle belongs to), or None: one side,
        ``wall_distance``.
    wall_side
        (N,) int: for each wall particle the side its extrapolation goes through (ignored for
        fluid), given with ``side_distance``.
    """

    fluid: np.ndarray
    wall_distance: np.ndarray
    wall_velocity: np.ndarray
    pressure_source: np.ndarray | None = None
    beta_max: float = math.inf
    side_distance: np.ndarray | None = None
    wall_side: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.fluid.shape[0]
        if self.wall_distance.shape != (n,) or self.wall_velocity.shape[0] != n:
            raise ValueError("walls: fluid, wall_distance and wall_velocity need one entry per particle")
        if self.pressure_source is not None:
            sources = self.pressure_source[~self.fluid]
            if self.pressure_source.shape != (n,) or not np.all(self.fluid[sources]):
                raise ValueError("walls: pressure_source must name a fluid particle for every wall particle")
        if not np.all(self.wall_distance > 0):
            raise ValueError("walls: wall_distance must be > 0 for every particle (none on the surface)")
        if (self.side_distance is None) != (self.wall_side is None):
            raise ValueError("walls: side_distance and wall_side go together")
        if self.side_distance is not None:
            table, side = self.extrapolation_table()
            if table.shape[0] != n or side.shape != (n,):
                raise ValueError("walls: side_distance and wall_side need one row per particle")
            wall = ~self.fluid
            if np.any(side[wall] < 0) or np.any(side[wall] >= table.shape[1]):
                raise ValueError("walls: wall_side must name a side for every wall particle")
            if not (np.all(table[self.fluid] > 0) and np.all(table[wall, side[wall]] > 0)):
                raise ValueError("walls: side_distance must be > 0 in front of every side (fluid) and behind a wall particle's own side")

    def extrapolation_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, n_sides) distances to the sides and (N,) the side of each particle (fluid rows: 0).

        Without sides, ``wall_distance`` as one column and side 0 everywhere.
        """
        if self.side_distance is None:
            return np.asarray(self.wall_distance, dtype=np.float64)[:, None], np.zeros(self.fluid.shape[0], dtype=np.int64)
        side = np.where(self.fluid, 0, np.asarray(self.wall_side, dtype=np.int64))
        return np.ascontiguousarray(self.side_distance, dtype=np.float64), side

    def extrapolation_factor(self, fluid_rows: np.ndarray, wall_columns: np.ndarray) -> np.ndarray:
        """β_ij for fluid particles i and wall particles j, pair by pair."""
        table, side = self.extrapolation_table()
        through = side[wall_columns]
        ratio = table[wall_columns, through] / table[fluid_rows, through]
        return np.minimum(self.beta_max, 1.0 + ratio)
