"""Particle shifting next to solid surfaces: the wall layer of the Lagrangian frame.

Fickian shifting (Lind et al. 2012), δx_i = -D ∇C_i with ∇C_i = Σ_j V_j ∇W_ij over fluid and
wall neighbours, evens out the particle concentration. Next to a solid it is not enough on its
own. Where the flow speeds up along a no-slip surface (the lid of a cavity leaving a corner,
the flank of a cylinder) the particles of the first layer are stretched along the surface and
drawn towards it: the continuous streamlines converge there, d·u_t ≈ const. A layer that is
thinner along the normal and sparser along the surface has about the concentration of an even
one, so ∇C hardly sees it, and the layer ends on the surface. The wall particles' pressure
mirrors also assume the first layer at the mirror distance: each wall particle copies the
pressure of the fluid particle nearest to its image, and a first layer off that distance turns
tangential pressure gradients into normal ones, which push particles through the surface.

:func:`keep_off_surfaces` is the position constraint that the frame applies after every
displacement (the predicted motion and the shift): a fluid particle that ends closer than
``min_distance`` to a surface (but still on the fluid side) is reflected off the level set
d = ``min_distance`` back into the fluid, along the surface normal. With ``min_distance`` half
a particle spacing, the distance of the first wall layer behind the surface, the first fluid
layer slides along the surface near where the wall particles' images lie, which is where a
lattice start puts it (the boundary-conforming first layer of mirror-particle ISPH, Lind et
al. 2012, King & Lind 2021, here kept by a constraint instead of by rebuilding mirrors).
Reflection rather than projection onto the level set: a projection maps every point of a
corner's square of side ``min_distance`` onto its vertex, so that the particles the flow
drives into a cavity's corner would pile up on one point. The constraint moves particles
without correcting their fields: a particle held at the layer while the flow carries it
towards the surface would otherwise be Taylor-corrected against the flow every step, which is
forward-Euler convection with a central gradient and grows without bound. A particle that a
single displacement carries onto or through a surface is not moved back: the frame's wall
check ends that run as diverged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from solver.box import Box
from solver.flow.surfaces import WallSurface
from solver.kernels import KERNELS, Kernel
from solver.operators import Stencil


def keep_off_surfaces(points: np.ndarray, surfaces: Sequence[WallSurface], min_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """``points`` with those in 0 < d < ``min_distance`` of a surface reflected off the level set d = ``min_distance``.

    Each surface in turn moves such a point along its normal by 2 (``min_distance`` - d), to
    d' = 2 ``min_distance`` - d (for two perpendicular planes, a corner, the two moves are
    independent; a surface with concave corners of its own moves a point again, up to once
    per axis, while it is left within ``min_distance`` of another of its faces); distinct
    points stay distinct. Points on or behind a surface (d ≤ 0) are left
    where they are. Returns the new points (a copy) and the length of every move made (one per
    point and surface moved).
    """
    moved = np.array(points, dtype=np.float64, copy=True)
    lengths = [np.zeros(0)]
    if min_distance <= 0:
        return moved, lengths[0]
    for surface in surfaces:
        distance = surface.signed_distance(moved)
        close = np.flatnonzero((distance > 0) & (distance < min_distance))
        # a surface with concave corners of its own (the staircase of WallVoxels) can leave a
        # point reflected off one face within min_distance of another: the points moved are
        # looked at again, at most once per further axis; off a plane, a cylinder or a box a
        # reflected point is at 2 min_distance - d and never moves twice
        for sweep in range(moved.shape[1]):
            if close.size == 0:
                break
            if sweep:
                distance_now = surface.signed_distance(moved[close])
                keep = (distance_now > 0) & (distance_now < (1.0 - 1e-9) * min_distance)
                close, gap = close[keep], distance_now[keep]
                if close.size == 0:
                    break
            else:
                gap = distance[close]
            # reflected off the level set d = min_distance, not projected onto it: projection
            # maps every point of a corner's square of side min_distance onto its vertex
            move = 2.0 * (min_distance - gap)
            moved[close] += move[:, None] * surface.normal(moved[close])
            lengths.append(move)
    return moved, np.concatenate(lengths)


#: The anti-pairing term of the concentration gradient, after Lind et al. (2012) and Monaghan's
#: (2000) tensile-instability correction: a pair closer than the spacing Δp counts
#: 1 + R ((W_ij / W(Δp))ⁿ - 1) times, R and n here.
PAIRING_WEIGHT, PAIRING_EXPONENT = 0.2, 4


def concentration_gradient(
    stencil: Stencil, rows: np.ndarray, spacing: float | None = None, pairing: float = 0.0, paired: np.ndarray | None = None
) -> np.ndarray:
    """∇C_i = Σ_j V_j [1 + R ((W_ij / W(Δp))ⁿ - 1)₊] ∇W_ij over every neighbour, for the particles ``rows`` (bool, N), (n_rows, dim).

    ``spacing`` is Δp and ``pairing`` R (:data:`PAIRING_WEIGHT` is Lind et al.'s; n is
    :data:`PAIRING_EXPONENT`); ``spacing`` None or ``pairing`` 0 gives the plain Σ_j V_j ∇W_ij.
    ``paired`` (bool, N): the particles whose rows carry the term (None: every row); the
    frame gives it to the fluid within a kernel support of a surface.

    The plain sum is blind to a close pair: ∇W vanishes at r = 0 for the smooth kernels, so
    two particles that a converging flow has pushed together are pushed apart only in
    proportion to their distance. The weight, 1 + R ((W(0)/W(Δp))ⁿ - 1) at r → 0 (3.9 for the
    Wendland C2 kernel at h 1.6 Δp, 5.2 at 1.5 Δp), stiffens that repulsion; it is 1 at r ≥ Δp
    and leaves the sum zero on a lattice, where every pair has its mirror. Lind et al.'s own
    weight 1 + R (W_ij/W(Δp))ⁿ also weighs every pair at Δp and beyond by up to 1 + R, which
    moves the particles of a sheared lattice: measured once (the weight set by hand) on the Lagrangian ``eof_channel`` (ζ 1,
    κ 2, nx 10, 200 steps) it raised the PB Newton iterations from 378 to 475 and the mean
    velocity error from 0.0050 to 0.0065, where this weight changes nothing. Measured on a
    charged 3D image (``python benchmarks/lagrangian_walls.py --images``): with the plain sum
    76 of 2 424 particles end closer than 0.3 Δp to a neighbour, the closest 0.001 Δp apart;
    with this weight none, the closest 0.33 Δp.
    """
    neighbours = stencil.neighbours
    weights = stencil.volume[neighbours.indices]
    pair_rows = neighbours.row_of_pairs()
    if spacing is not None and pairing > 0:
        kernel_dp = float(stencil.kernel.value(np.array([float(spacing)]), stencil.h, stencil.dim)[0])
        ratio = (stencil.kernel.value(neighbours.r, stencil.h, stencil.dim) / kernel_dp) ** PAIRING_EXPONENT
        term = pairing * np.maximum(ratio - 1.0, 0.0)
        if paired is not None:
            term = np.where(np.asarray(paired, dtype=bool)[pair_rows], term, 0.0)
        weights = weights * (1.0 + term)
    gradient = np.stack(
        [np.bincount(pair_rows, stencil.grad_w[:, a] * weights, minlength=stencil.n_particles) for a in range(stencil.dim)], axis=1
    )
    return gradient[rows]


def settle(
    points: np.ndarray,
    fluid: np.ndarray,
    volume: np.ndarray,
    box: Box,
    h: float,
    kernel: str | Kernel,
    surfaces: Sequence[WallSurface],
    min_distance: float,
    iterations: int = 200,
    coefficient: float = 0.1,
    max_step: float = 0.1,
    pairing: float = 0.0,
) -> tuple[np.ndarray, float]:
    """A start for moving particles: the fluid rows of ``points`` relaxed among the fixed wall particles, at rest.

    Each iteration shifts every fluid particle by δx = -``coefficient`` h² ∇C (with the
    anti-pairing weight ``pairing`` on every row, :func:`concentration_gradient`; 0: the plain
    gradient, which spreading a lattice start needs; capped at
    ``max_step`` spacings) and applies :func:`keep_off_surfaces`, with ``min_distance`` the
    frame's wall layer: the lattice particles that a curved surface leaves closer than that are
    spread into an even first layer instead of being pushed onto it all at once by the frame's
    first step. The fluid is at rest, so no field needs correcting. Returns the relaxed points
    (wall rows unchanged) and the largest shift of the last iteration, in spacings.
    """
    kernel = KERNELS[kernel] if isinstance(kernel, str) else kernel
    fluid = np.asarray(fluid, dtype=bool)
    settled = np.array(points, dtype=np.float64, copy=True)
    spacing = float(np.mean(np.asarray(volume)[fluid]) ** (1.0 / settled.shape[1]))
    fluid_points, _ = keep_off_surfaces(settled[fluid], surfaces, min_distance)
    settled[fluid] = box.wrap(fluid_points)
    largest = 0.0
    for _ in range(iterations):
        stencil = Stencil.build(settled, volume, box, h, kernel)
        shift = -coefficient * h * h * concentration_gradient(stencil, fluid, spacing, pairing)
        length = np.sqrt((shift**2).sum(axis=1))
        too_far = length > max_step * spacing
        shift[too_far] *= (max_step * spacing / length[too_far])[:, None]
        fluid_points, _ = keep_off_surfaces(settled[fluid] + shift, surfaces, min_distance)
        settled[fluid] = box.wrap(fluid_points)
        largest = float(length.max()) / spacing
    return settled, largest
