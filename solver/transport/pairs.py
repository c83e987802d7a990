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
  the value c_k of its mirror fluid particle k and the no-slip velocity u_g = 2u_w - u_k
  (odd about the wall's velocity u_w, as the flow solver's no-slip ghosts), and the pair's
  flux F_{i,gk} is exchanged between i and k, half each way: i gains ½F_{i,gk}, k loses it.
  The exchange is internal, so nothing crosses a zero-flux wall, to round-off, on any
  surface. On a plane wall the reflected pair (k, g_i) carries the even part of F_{i,gk} with
  the opposite sign, so i receives all of it; of the odd part (from the odd velocity) it
  receives ½(F_{i,gk} - F_{k,gi}). Measured on ``slit_dispersion`` (Pe 10 and 30, dispersion
  error at 16 and 32 particles across): the mirrored velocity R u_k (even, with which the
  exchange is exact on plane walls) gave 1.0 % and 2.6 % at 16; the no-slip ghost 0.13 % and
  0.32 % at 16, 0.04 % and 0.10 % at 32. Dropping the wall pairs (a pair that "carries no
  flux", what happens without mirrors) cuts the stencil next to the wall: errors 2.8 %,
  7.5 % and 14.7 % at Pe 0, 10 and 30 (16 across), against 1e-6, 0.13 % and 0.32 %.

Normalisation. On a lattice the kernel sums Σ_j a_ij r_ij² and Σ_j V_j x_ji·∇_iW_ij miss
their continuous values (2 dim and dim) by factors fixed by h/dx, not by dx: diffusion came
out 2.6 % slow and the central advection 2.6 % slow (both sums are 0.974 of their value at
h = 1.3 dx, Wendland C2; the sums are invariant under scaling the lattice). Both weights are
multiplied by the pair average of per-particle factors,
½(s_i + s_j) and ½(t_i + t_j) (:func:`laplacian_normalisation`, :func:`gradient_normalisation`),
which keeps g symmetric and q antisymmetric, hence the scheme conservative; the partner of a
ghost pair is its mirror particle, of a fixed-boundary pair the fluid particle itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.transport.boundaries import TransportBoundaries


def diffusive_conductance(volume_i: np.ndarray, volume_j: np.ndarray, dx: np.ndarray, r: np.ndarray, grad_w: np.ndarray, peclet: float, eta2: float) -> np.ndarray:
    """g_ij = -(2/Pe) V_i V_j (x_ij·∇W_ij) / (r² + η²) of every pair (symmetric in i, j)."""
    projection = np.einsum("ka,ka->k", dx, grad_w)
    return -2.0 / peclet * volume_i * volume_j * projection / (r * r + eta2)


def laplacian_normalisation(rows: np.ndarray, n: int, volume_j: np.ndarray, dx: np.ndarray, r: np.ndarray, grad_w: np.ndarray, eta2: float) -> np.ndarray:
    """s_i = 2 dim / Σ_j a_ij r_ij², a_ij = -2 V_j (x_ij·∇W_ij)/(r² + η²), over each particle's whole stencil.

    Σ_j a_ij x_ij ⊗ x_ij = 2 I is what makes Σ_j a_ij (c_j - c_i) exact for quadratics; the
    lattice sum misses it by a factor set by h/dx alone (not by dx): 0.974 for Wendland C2 at
    h = 1.3 dx (measured: the variance of a diffusing pulse grew 2.6 % too slowly at every
    resolution). s_i rescales the trace back to 2 dim.
    """
    projection = np.einsum("ka,ka->k", dx, grad_w)
    moment = np.bincount(rows, -2.0 * volume_j * projection * r * r / (r * r + eta2), minlength=n)
    return dx.shape[1] * 2.0 / np.where(moment > 0, moment, np.inf)


def gradient_normalisation(rows: np.ndarray, n: int, volume_j: np.ndarray, dx: np.ndarray, grad_w: np.ndarray) -> np.ndarray:
    """t_i = dim / Σ_j V_j x_ji·∇_iW_ij over each particle's whole stencil.

    Σ_j V_j x_ji ⊗ ∇_iW_ij = I makes the gradient exact for linear fields; on a lattice its
    trace misses dim by a factor set by h/dx alone, and the central flux then advects at t_i⁻¹
    times the velocity (measured: the Taylor part of the dispersion, ∝ U², came out 4 % low at
    16 and at 32 particles across, h = 1.3 dx).
    """
    moment = np.bincount(rows, -volume_j * np.einsum("ka,ka->k", dx, grad_w), minlength=n)
    return dx.shape[1] / np.where(moment > 0, moment, np.inf)


def advective_coefficient(volume_i: np.ndarray, volume_j: np.ndarray, velocity_sum: np.ndarray, grad_w: np.ndarray) -> np.ndarray:
    """q_ij = -½ V_i V_j (u_i + u_j)·∇_iW_ij, with ``velocity_sum`` = u_i + u_j (antisymmetric)."""
    return -0.5 * volume_i * volume_j * np.einsum("ka,ka->k", velocity_sum, grad_w)


def no_slip_ghost(mirror_velocity: np.ndarray, wall_velocity: np.ndarray) -> np.ndarray:
    """u_g = 2 u_w - u_k: the velocity extended linearly through a no-slip wall from the mirror particle k."""
    return 2.0 * wall_velocity - mirror_velocity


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
    mirror
        (m,) the fluid particle at the mirror image of j through that surface (-1: none, the
        ghost then copies i), or None when the boundaries have no mirrors.
    """

    rows: np.ndarray
    columns: np.ndarray
    pair: np.ndarray
    fluid_distance: np.ndarray
    boundary_distance: np.ndarray
    surface: np.ndarray
    mirror: np.ndarray | None = None

    @property
    def ratio(self) -> np.ndarray:
        """ρ = d_j / d_i."""
        return self.boundary_distance / self.fluid_distance


def boundary_pairs(boundaries: TransportBoundaries, rows: np.ndarray, columns: np.ndarray, pair: np.ndarray, dx: np.ndarray) -> BoundaryPairs:
    """d_i = -n_j·x_ij - d_j and s_ij = x_i - d_i/(d_i + d_j) x_ij (minimum-image x_ij).

    With ``boundaries.pair_geometry`` each pair's surface is the one it crosses instead
    (a staircase of voxels, whose corners have no single plane per boundary particle).
    """
    if boundaries.pair_geometry is not None:
        crossing = boundaries.pair_geometry(rows, columns, dx)
        if not (np.all(crossing.fluid_distance > 0) and np.all(crossing.boundary_distance > 0)):
            raise ValueError("transport boundaries: a pair's surface crossing must lie strictly between its particles")
        return BoundaryPairs(rows, columns, pair, crossing.fluid_distance, crossing.boundary_distance, crossing.surface, crossing.mirror)
    normal, depth = boundaries.normal[columns], boundaries.depth[columns]
    fluid_distance = -np.einsum("ka,ka->k", normal, dx) - depth
    if not np.all(fluid_distance > 0):
        raise ValueError("transport boundaries: a fluid particle lies on or behind the surface of a boundary particle it sees")
    fraction = fluid_distance / (fluid_distance + depth)
    surface = boundaries.points[rows] - fraction[:, None] * dx
    mirror = None if boundaries.mirror is None else boundaries.mirror[columns]
    return BoundaryPairs(rows, columns, pair, fluid_distance, depth, surface, mirror)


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
