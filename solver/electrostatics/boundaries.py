"""Charged and insulating surfaces of the Poisson–Boltzmann problem.

Boundary particles fill the kernel support behind every surface, as the flow's walls do
(:mod:`solver.flow.boundaries`). A charged surface (Dirichlet ψ = ζ) uses the Morris/Holmes
extrapolation: a boundary particle j seen from an electrolyte particle i carries the value
extrapolated linearly through the surface, ψ_j - ζ = -(d_j/d_i)(ψ_i - ζ), so the pair's
difference is ψ_j - ψ_i = β_ij (ζ - ψ_i), β_ij = min(β_max, 1 + d_j/d_i). An insulating
surface (zero normal derivative) lets a boundary particle copy ψ of its mirror image, the
electrolyte particle ``mirror[j]``; without mirrors its pairs drop out.

The Gouy–Chapman initial guess needs, for every electrolyte particle, the distance to the
nearest *charged* surface and that surface's ζ. :func:`charged_surface_distance` finds both
on the stencil's neighbour graph, so no analytic description of the geometry is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from solver.operators import Stencil


@dataclass(frozen=True)
class ChargedSurfaces:
    """Which particles are electrolyte, and the surfaces the others belong to.

    Attributes
    ----------
    electrolyte
        (N,) bool: True for electrolyte (fluid) particles.
    surface_distance
        (N,) > 0: electrolyte: distance to the nearest boundary surface; boundary particles:
        distance behind their surface.
    zeta
        (N,) potential of the surface each boundary particle belongs to (ignored for
        electrolyte and insulating particles).
    charged
        (N,) bool: boundary particle of a charged (Dirichlet ζ) surface; False: insulating.
    mirror
        (N,) int: for insulating boundary particles the electrolyte particle at the mirror
        image (as :attr:`solver.flow.Walls.pressure_source`), or None.
    beta_max
        Cap of the extrapolation factor β (default none, as for the flow's walls).
    """

    electrolyte: np.ndarray
    surface_distance: np.ndarray
    zeta: np.ndarray
    charged: np.ndarray
    mirror: np.ndarray | None = None
    beta_max: float = math.inf

    def __post_init__(self) -> None:
        electrolyte = np.asarray(self.electrolyte, dtype=bool)
        n = electrolyte.shape[0]
        object.__setattr__(self, "electrolyte", electrolyte)
        object.__setattr__(self, "surface_distance", np.asarray(self.surface_distance, dtype=np.float64))
        object.__setattr__(self, "zeta", np.asarray(self.zeta, dtype=np.float64))
        object.__setattr__(self, "charged", np.asarray(self.charged, dtype=bool) & ~electrolyte)
        if any(a.shape != (n,) for a in (self.surface_distance, self.zeta, self.charged)):
            raise ValueError("surfaces: electrolyte, surface_distance, zeta and charged need one entry per particle")
        if not np.all(self.surface_distance > 0) or not np.all(np.isfinite(self.surface_distance)):
            raise ValueError("surfaces: surface_distance must be finite and > 0 for every particle (none on a surface)")
        if not np.all(np.isfinite(self.zeta[self.charged])):
            raise ValueError("surfaces: zeta must be finite on every charged boundary particle")
        if not electrolyte.any():
            raise ValueError("surfaces: there are no electrolyte particles")
        if self.mirror is not None:
            mirror = np.asarray(self.mirror, dtype=np.int64)
            object.__setattr__(self, "mirror", mirror)
            insulating = self.insulating
            if mirror.shape != (n,) or not np.all((mirror[insulating] >= 0) & (mirror[insulating] < n)):
                raise ValueError("surfaces: mirror needs one particle index per particle")
            if not np.all(electrolyte[mirror[insulating]]):
                raise ValueError("surfaces: mirror must name an electrolyte particle for every insulating particle")
        if not (self.beta_max >= 1.0):
            raise ValueError(f"surfaces: beta_max must be >= 1, got {self.beta_max!r}")

    @property
    def insulating(self) -> np.ndarray:
        """(N,) bool: boundary particles of insulating surfaces."""
        return ~self.electrolyte & ~self.charged

    @property
    def zeta_range(self) -> tuple[float, float]:
        """[min(0, ζ_min), max(0, ζ_max)]: the solution's bounds (maximum principle)."""
        zeta = self.zeta[self.charged]
        if zeta.size == 0:
            return 0.0, 0.0
        return min(0.0, float(zeta.min())), max(0.0, float(zeta.max()))

    def extrapolation_factor(self, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """β_ij for electrolyte particles i and charged boundary particles j, pair by pair."""
        ratio = self.surface_distance[columns] / self.surface_distance[rows]
        return np.minimum(self.beta_max, 1.0 + ratio)


def charged_surface_distance(stencil: Stencil, surfaces: ChargedSurfaces) -> tuple[np.ndarray, np.ndarray]:
    """Distance of every electrolyte particle to the nearest charged surface, and its ζ.

    An electrolyte particle i next to a charged boundary particle j is r_ij - d_j from j's
    surface (exact for a plane with j right behind i, an overestimate otherwise), so the
    nearest of those seeds the distance; farther particles add path lengths over the
    neighbour graph (Dijkstra from a virtual source). Graph paths overestimate straight
    distances by a few per cent on SPH stencils: good enough for an initial guess.

    Returns
    -------
    distance, zeta
        (n_electrolyte,) each; ``inf`` and 0 where no charged surface is reachable.
    """
    electrolyte, charged = surfaces.electrolyte, surfaces.charged
    n_all = electrolyte.shape[0]
    number = np.full(n_all, -1, dtype=np.int64)
    n = int(electrolyte.sum())
    number[electrolyte] = np.arange(n)
    rows = stencil.neighbours.row_of_pairs()
    columns, r = stencil.neighbours.indices, stencil.neighbours.r
    seed_pairs = electrolyte[rows] & charged[columns]
    if not seed_pairs.any():
        return np.full(n, np.inf), np.zeros(n)
    seed_rows = number[rows[seed_pairs]]
    seed_distance = np.maximum(r[seed_pairs] - surfaces.surface_distance[columns[seed_pairs]], 1e-12 * stencil.h)
    # the closest charged particle of each seeded row gives its distance and ζ
    order = np.lexsort((seed_distance, seed_rows))
    first = np.ones(order.size, dtype=bool)
    first[1:] = seed_rows[order][1:] != seed_rows[order][:-1]
    best = order[first]
    seeds, seed_d = seed_rows[best], seed_distance[best]
    seed_zeta = surfaces.zeta[columns[seed_pairs]][best]
    inner = electrolyte[rows] & electrolyte[columns]
    source = n  # virtual node
    graph = sp.coo_matrix(
        (
            np.concatenate([np.maximum(r[inner], 1e-12 * stencil.h), seed_d]),
            (np.concatenate([number[rows[inner]], np.full(seeds.size, source)]), np.concatenate([number[columns[inner]], seeds])),
        ),
        shape=(n + 1, n + 1),
    ).tocsr()
    distance, predecessor = dijkstra(graph, directed=True, indices=source, return_predecessors=True)
    distance = distance[:n]
    # follow the shortest-path tree back to the seed each particle hangs from
    root = predecessor[:n].astype(np.int64)
    root = np.where((root == source) | (root < 0), np.arange(n), root)
    while True:
        jumped = root[root]
        if np.array_equal(jumped, root):
            break
        root = jumped
    zeta_of_seed = np.zeros(n)
    zeta_of_seed[seeds] = seed_zeta
    zeta = np.where(np.isfinite(distance), zeta_of_seed[root], 0.0)
    return distance, zeta
