"""Pair fluxes of advection–diffusion on fixed particles: the one place that writes them.

The discrete equation of fluid particle i is V_i dc_i/dt = Σ_j F_ij, every flux into i.

Diffusion (Brookshaw 1985; Morris, Fox & Zhu 1997, eq. 10, symmetric pair weight):

    F^D_ij = g_ij (c_j - c_i),   g_ij = -(2/Pe) V_i V_j (x_ij·∇_i W_ij) / (r_ij² + η²).

g_ij = g_ji because x_ij·∇_iW_ij = r W'(r) is even, so F^D_ij = -F^D_ji between fluid
particles: the sum Σ_i V_i c_i changes only through boundary pairs. The corrected Laplacian
of :mod:`solver.operators` (Fatehi & Manzari 2011) is second-order consistent on any cloud but
its pair weights are not symmetric, hence not conservative; on the lattices used here the
symmetric form is already second order (measured in ``tests/solver/test_transport_slit.py``).

Advection (central, non-dissipative):

    F^A_ij = q_ij (c_i + c_j),   q_ij = -½ V_i V_j (u_i + u_j)·∇_i W_ij,

antisymmetric since ∇_iW_ij = -∇_jW_ji. Expanding c_j, u_j about x_i,
Σ_j F^A_ij / V_i → -½[c∇·u + u·∇c + ∇·(cu)] = -∇·(cu). Its contribution to d/dt Σ V c²/2 is
-½ Σ_i V_i c_i² Σ_j V_j (u_i + u_j)·∇_iW_ij: zero for a field whose discrete divergence in that
form vanishes (any u = U(y) x̂ on a lattice, by symmetry in x), so there is no numerical
diffusion in space. An upwind flux would add about |u| dx / 2: at Pe = 30 with 16 particles
across a unit slit, 0.03 against D = 0.033.

Boundary pairs (fluid i, boundary particle j on a plane surface, d_i and d_j the distances to
it, ρ = d_j / d_i, β = 1 + ρ as in :mod:`solver.flow.boundaries`):

- ``FIXED`` (c = c_b at the crossing point s_ij): ghost c_j = c_b - ρ (c_i - c_b) (linear
  extrapolation along the pair), so F^D = g β (c_b - c_i); advection with the ghost value and
  u_j = u_i (zero normal derivative of u through an inlet). Both are counted as inflow.
- ``REACTIVE``: the ghost is the mirror value c_k (k the fluid particle at the ghost's
  mirror image, a distance d_j inside) corrected by the Robin condition's normal derivative:
  the odd part of c across the surface is c(-d_j) = c(d_j) - 2 d_j ∂_y c(0) + O(d_j³), y into
  the fluid, with ∂_y c(0) = Pe Da c_s and c_s = c_k / (1 + κ_j) + O(d_j²), κ_j = Pe Da d_j:

      c_j = μ_j c_k,   μ_j = (1 - κ_j) / (1 + κ_j),   F^D = g (μ_j c_k - c_i),

  counted as consumption. μ → 1 is the zero-flux mirror, μ → -1 (Da → ∞) the odd mirror of
  c = 0. The ghost is exact to O(d³), which a Robin (or Neumann) boundary needs for second
  order: near such a boundary the discrete Green's function is O(1), so an O(d²) ghost error
  (an O(1) truncation error in a layer of width d) gives an O(d) solution error. Measured:
  the brief's surface value c_s = c_i / (1 + κ_i) with the linear ghost c_j = c_s - ρ (c_i -
  c_s) (exact to O(d²)) converged at first order (relative L2 error 1.16e-3, 4.6e-4, 2.1e-4
  for 10, 20, 40 particles across, Da = 0.1, Pe = 1). The price is a non-symmetric matrix
  (the coefficient of c_k in row i is g μ_j, of c_i in row k is g μ_i).
- ``ZERO_FLUX`` and the advection of ``REACTIVE`` walls (u·n = 0 there): the ghost takes
  the value c_k of its mirror fluid particle k and the mirrored velocity R u_k, R = I - 2nnᵀ,
  and the pair's flux is exchanged between i and k, half each way: i gains ½F_{i,gk} and k
  loses it. On a plane wall the pair (k, g_i) carries exactly -F_{i,gk} (reflect the pair),
  so i receives the full ghost-completed flux F_{i,gk}, and on any surface the exchange is
  internal: nothing crosses a zero-flux wall, to round-off. Dropping the wall pairs instead
  (the brief's "no flux") cuts the stencil: a particle next to a wall then sees about 70 %
  of the tangential Laplacian weight and of the advective normalisation Σ_j V_j x_ji ∂_xW_ij.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.transport.boundaries import TransportBoundaries


def diffusive_conductance(volume_i: np.ndarray, volume_j: np.ndarray, dx: np.ndarray, r: np.ndarray, grad_w: np.ndarray, peclet: float, eta2: float) -> np.ndarray:
    """g_ij = -(2/Pe) V_i V_j (x_ij·∇W_ij) / (r² + η²) of every pair (symmetric in i, j)."""
    projection = np.einsum("ka,ka->k", dx, grad_w)
    return -2.0 / peclet * volume_i * volume_j * projection / (r * r + eta2)


def advective_coefficient(volume_i: np.ndarray, volume_j: np.ndarray, velocity_sum: np.ndarray, grad_w: np.ndarray) -> np.ndarray:
    """q_ij = -½ V_i V_j (u_i + u_j)·∇_iW_ij, with ``velocity_sum`` = u_i + u_j (antisymmetric)."""
    return -0.5 * volume_i * volume_j * np.einsum("ka,ka->k", velocity_sum, grad_w)


def reflect(vectors: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """R u = u - 2 (u·n) n, pair by pair."""
    return vectors - 2.0 * np.einsum("ka,ka->k", vectors, normals)[:, None] * normals


@dataclass(frozen=True)
class BoundaryPairs:
    """Geometry of the (fluid i, boundary j) pairs.

    Attributes
    ----------
    rows, columns
        Particle indices of i (fluid) and j (boundary) in the stencil.
    pair
        Index of each pair in the stencil's pair arrays.
    fluid_distance, boundary_distance
        d_i and d_j to the surface of particle j.
    surface
        (m, dim) s_ij, where the line from x_i to x_j crosses that surface.
    """

    rows: np.ndarray
    columns: np.ndarray
    pair: np.ndarray
    fluid_distance: np.ndarray
    boundary_distance: np.ndarray
    surface: np.ndarray

    @property
    def ratio(self) -> np.ndarray:
        """ρ = d_j / d_i."""
        return self.boundary_distance / self.fluid_distance


def boundary_pairs(boundaries: TransportBoundaries, rows: np.ndarray, columns: np.ndarray, pair: np.ndarray, dx: np.ndarray) -> BoundaryPairs:
    """d_i = -n_j·x_ij - d_j and s_ij = x_i - d_i/(d_i + d_j) x_ij (minimum-image x_ij)."""
    normal, depth = boundaries.normal[columns], boundaries.depth[columns]
    fluid_distance = -np.einsum("ka,ka->k", normal, dx) - depth
    if not np.all(fluid_distance > 0):
        raise ValueError("transport boundaries: a fluid particle lies on or behind the surface of a boundary particle it sees")
    fraction = fluid_distance / (fluid_distance + depth)
    surface = boundaries.points[rows] - fraction[:, None] * dx
    return BoundaryPairs(rows, columns, pair, fluid_distance, depth, surface)


def fixed_diffusion(conductance: np.ndarray, pairs: BoundaryPairs, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F^D = g β (c_b - c_i) = γ c_i + σ: returns (γ, σ) per pair."""
    weight = conductance * (1.0 + pairs.ratio)
    return -weight, weight * value


def fixed_advection(coefficient: np.ndarray, pairs: BoundaryPairs, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F^A = q (c_i + c_j), c_j = c_b - ρ (c_i - c_b): returns (γ, σ) per pair."""
    ratio = pairs.ratio
    return coefficient * (1.0 - ratio), coefficient * (1.0 + ratio) * value


def reactive_ghost_factor(pairs: BoundaryPairs, peclet: float, damkohler: np.ndarray) -> np.ndarray:
    """μ_j = (1 - κ_j) / (1 + κ_j), κ_j = Pe Da d_j: the reactive ghost is μ_j times its mirror value."""
    kappa = peclet * damkohler * pairs.boundary_distance
    return (1.0 - kappa) / (1.0 + kappa)
