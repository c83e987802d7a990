"""Shifting next to surfaces and between particles (solver/flow/shifting.py).

keep_off_surfaces moves a point at 0 < d < d_min from a surface along that surface's normal to
d' = 2 d_min - d (a reflection off the level set d = d_min), leaves points with d ≥ d_min or
d ≤ 0 where they are, and reports one length per move: exact statements on planes, a corner
and a circle. The concentration gradient's anti-pairing term (Lind et al. 2012) weighs each
pair closer than Δp by 1 + R ((W_ij/W(Δp))⁴ - 1): zero on a lattice, that weight on each
pair, and a close pair parted where the plain gradient leaves it close.
"""

import math

import numpy as np
import pytest

from solver.box import Box
from solver.flow.shifting import PAIRING_EXPONENT, PAIRING_WEIGHT, concentration_gradient, keep_off_surfaces, settle
from solver.flow.surfaces import WallCylinder, WallPlane
from solver.kernels import KERNELS
from solver.operators import Stencil

FLOOR = WallPlane(1, 0.0, 1.0)
LEFT = WallPlane(0, 0.0, 1.0)


def test_a_point_too_close_to_a_plane_is_reflected_along_the_normal_only() -> None:
    points = np.array([[0.3, 0.02], [0.4, 0.05], [0.5, 0.2], [0.6, -0.01], [0.7, 0.0]])
    moved, lengths = keep_off_surfaces(points, (FLOOR,), 0.05)
    np.testing.assert_allclose(moved, [[0.3, 0.08], [0.4, 0.05], [0.5, 0.2], [0.6, -0.01], [0.7, 0.0]], atol=1e-15)
    np.testing.assert_allclose(lengths, [0.06])  # the point at exactly d_min is not moved
    assert points[0, 1] == 0.02  # the input is not changed


def test_a_corner_moves_a_point_out_of_both_layers_and_keeps_distinct_points_distinct() -> None:
    moved, lengths = keep_off_surfaces(np.array([[0.01, 0.03], [0.2, 0.01], [0.02, 0.04]]), (LEFT, FLOOR), 0.05)
    np.testing.assert_allclose(moved, [[0.09, 0.07], [0.2, 0.09], [0.08, 0.06]], atol=1e-15)
    np.testing.assert_allclose(sorted(lengths), [0.02, 0.04, 0.06, 0.08, 0.08])


def test_a_circle_moves_a_point_radially_to_the_layer() -> None:
    cylinder = WallCylinder((0.5, 0.5), 0.2, Box.periodic_cube(1.0, 2))
    angle = np.linspace(0.0, 2 * math.pi, 7, endpoint=False)
    radius = np.array([0.21, 0.201, 0.3, 0.19, 0.2 + 1e-3, 0.25, 0.23])
    points = 0.5 + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    moved, lengths = keep_off_surfaces(points, (cylinder,), 0.02)
    new_radius = np.sqrt(((moved - 0.5) ** 2).sum(axis=1))
    np.testing.assert_allclose(new_radius, [0.23, 0.239, 0.3, 0.19, 0.239, 0.25, 0.23], atol=1e-15)
    np.testing.assert_allclose(np.arctan2(moved[:, 1] - 0.5, moved[:, 0] - 0.5) % (2 * math.pi), angle, atol=1e-12)
    assert lengths.size == 3


def test_no_layer_moves_nothing() -> None:
    points = np.array([[0.3, 0.001]])
    moved, lengths = keep_off_surfaces(points, (FLOOR,), 0.0)
    np.testing.assert_array_equal(moved, points)
    assert lengths.size == 0


@pytest.mark.parametrize("d_min", [0.01, 0.1])
def test_every_moved_point_ends_on_the_layer(d_min: float) -> None:
    rng = np.random.default_rng(7)
    points = rng.uniform(0.0, 1.0, (500, 2)) * [1.0, 0.2]
    moved, _ = keep_off_surfaces(points, (FLOOR,), d_min)
    assert moved[:, 1].min() >= d_min * (1 - 1e-12)
    np.testing.assert_array_equal(moved[:, 0], points[:, 0])


def _lattice(n: int, dim: int) -> tuple[np.ndarray, np.ndarray, Box]:
    axis = (np.arange(n) + 0.5) / n
    points = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    return points, np.full(points.shape[0], n**-dim), Box((0.0,) * dim, (1.0,) * dim, (True,) * dim)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_anti_pairing_term_leaves_a_lattice_without_a_gradient(dim: int) -> None:
    points, volume, box = _lattice(10, dim)
    stencil = Stencil.build(points, volume, box, 1.6 / 10, "wendland_c2")
    gradient = concentration_gradient(stencil, np.ones(points.shape[0], dtype=bool), spacing=0.1, pairing=PAIRING_WEIGHT)
    assert np.abs(gradient).max() < 1e-10 * np.abs(stencil.grad_w).max()


@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_a_pair_closer_than_the_spacing_weighs_one_plus_r_times_the_kernel_ratio_to_the_fourth_less_one(kernel: str) -> None:
    rng = np.random.default_rng(3)
    points, volume, box = _lattice(12, 2)
    points = box.wrap(points + rng.uniform(-0.3, 0.3, points.shape) / 12)
    h, spacing, rows = 1.6 / 12, 1.0 / 12, np.ones(points.shape[0], dtype=bool)
    stencil = Stencil.build(points, volume, box, h, kernel)
    neighbours, model = stencil.neighbours, KERNELS[kernel]
    ratio = (model.value(neighbours.r, h, 2) / model.value(np.array([spacing]), h, 2)[0]) ** PAIRING_EXPONENT
    weight = np.where(neighbours.r < spacing, 1.0 + PAIRING_WEIGHT * (ratio - 1.0), 1.0)
    assert (weight > 1).any() and (weight == 1).any()
    expected = np.zeros((points.shape[0], 2))
    np.add.at(expected, neighbours.row_of_pairs(), volume[neighbours.indices, None] * weight[:, None] * stencil.grad_w)
    np.testing.assert_allclose(concentration_gradient(stencil, rows, spacing, PAIRING_WEIGHT), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    plain = np.zeros_like(expected)
    np.add.at(plain, neighbours.row_of_pairs(), volume[neighbours.indices, None] * stencil.grad_w)
    np.testing.assert_allclose(concentration_gradient(stencil, rows, spacing, pairing=0.0), plain, rtol=1e-12, atol=1e-12 * np.abs(plain).max())
    np.testing.assert_allclose(concentration_gradient(stencil, rows), plain, rtol=1e-12, atol=1e-12 * np.abs(plain).max())


def test_a_close_pair_is_parted_by_the_anti_pairing_term_and_not_by_the_plain_gradient() -> None:
    """A particle 0.05 Δp from its neighbour in a 12³ lattice, 20 relaxation steps (h 1.6 Δp).

    ∇W vanishes at r = 0, so the plain gradient pushes the pair apart in proportion to its
    distance: measured 0.14 Δp after the steps, against 0.76 Δp with R = 0.2.
    """
    points, volume, box = _lattice(12, 3)
    spacing = 1.0 / 12
    partner = int(np.flatnonzero(np.all(np.isclose(points, points[0] + [spacing, 0.0, 0.0]), axis=1))[0])
    points[0] = points[partner] - [0.05 * spacing, 0.0, 0.0]
    fluid = np.ones(points.shape[0], dtype=bool)
    apart = {}
    for pairing in (0.0, PAIRING_WEIGHT):
        settled, _ = settle(points, fluid, volume, box, 1.6 * spacing, "wendland_c2", (), 0.0, iterations=20, pairing=pairing)
        gap = settled[0] - settled[partner]
        apart[pairing] = float(np.linalg.norm(gap - np.round(gap))) / spacing
    assert apart[PAIRING_WEIGHT] > 0.6
    assert apart[0.0] < 0.3
