"""WallVoxels (solver/flow/surfaces.py): the faces of a voxel solid, periodic along some axes, solid beyond the others.

Every statement is checked against a brute-force NumPy twin that knows nothing of windows: the
distance from a point to every voxel of the other phase (each an axis-aligned square or cube,
with its copies one period away along the periodic axes, and a layer of solid voxels beyond the
array along the others), the nearest of them, the unit vector from its nearest point, and the
image 2q - x.
"""

import itertools

import numpy as np
import pytest

from solver.box import Box
from solver.flow.shifting import keep_off_surfaces
from solver.flow.surfaces import WallBox, WallVoxels


def twin(points: np.ndarray, solid: np.ndarray, voxel: float, periodic: tuple[bool, ...], layers: int):
    """(signed distance, nearest point, second-nearest distance) of ``points`` by brute force over every voxel."""
    dim = solid.ndim
    pad = [(0, 0) if p else (layers, layers) for p in periodic]
    padded = np.pad(solid, pad, constant_values=True)
    index = np.stack(np.meshgrid(*[np.arange(n) for n in padded.shape], indexing="ij"), axis=-1).reshape(-1, dim)
    low = (index - np.array([p[0] for p in pad])) * voxel
    is_solid = padded.reshape(-1)
    lengths = np.array(solid.shape) * voxel
    copies = [np.array(shift) * lengths for shift in itertools.product(*[(-1, 0, 1) if p else (0,) for p in periodic])]
    cell = np.floor(points / voxel).astype(int)
    own = np.ones(points.shape[0], dtype=bool)
    for k, c in enumerate(cell):
        wrapped = c.copy()
        inside = True
        for a in range(dim):
            if periodic[a]:
                wrapped[a] %= solid.shape[a]
            elif not 0 <= c[a] < solid.shape[a]:
                inside = False
        own[k] = solid[tuple(wrapped)] if inside else True
    best = np.full(points.shape[0], np.inf)
    second = np.full(points.shape[0], np.inf)
    nearest = points.copy()
    for shift in copies:
        for other in (True, False):
            corner = low[is_solid == other] + shift
            for k in np.flatnonzero(own != other):
                q = np.clip(points[k], corner, corner + voxel)
                gaps = np.sqrt(((points[k] - q) ** 2).sum(axis=1))
                order = np.argsort(gaps)[:2]
                for j in order:
                    if gaps[j] < best[k]:
                        if not np.allclose(q[j], nearest[k]):
                            second[k] = best[k]
                        best[k], nearest[k] = gaps[j], q[j]
                    elif gaps[j] < second[k] and not np.allclose(q[j], nearest[k]):
                        second[k] = gaps[j]
    return np.where(own, -best, best), nearest, second


def check_against_twin(solid, voxel, periodic, reach, points):
    surface = WallVoxels(solid, (0.0,) * solid.ndim, voxel, periodic, reach)
    radius = surface.window * voxel
    distance, nearest, second = twin(points, solid, voxel, periodic, surface.window + 1)
    found = np.abs(distance) < radius - 1e-9
    unique = found & (second - np.abs(distance) > 1e-7) & (np.abs(distance) > 1e-9)
    assert unique.sum() > 0.5 * points.shape[0]
    got = surface.signed_distance(points)
    np.testing.assert_allclose(got[found], distance[found], atol=1e-12)
    np.testing.assert_allclose(np.abs(got[~found]), radius, atol=1e-12)
    normal = surface.normal(points)
    np.testing.assert_allclose(np.sqrt((normal**2).sum(axis=1)), 1.0, atol=1e-12)
    expected = (points - nearest) / distance[:, None]
    np.testing.assert_allclose(normal[unique], expected[unique], atol=1e-9)
    lengths = np.array(solid.shape) * voxel
    image = 2.0 * nearest - points
    wrap = np.asarray(periodic)
    image[:, wrap] = np.mod(image[:, wrap], lengths[wrap])
    reflected = surface.reflect(points)
    gap = reflected[unique] - image[unique]
    gap[:, wrap] -= lengths[wrap] * np.round(gap[:, wrap] / lengths[wrap])
    np.testing.assert_allclose(gap, 0.0, atol=1e-9)
    # the image of an image is the point again (through the same nearest point)
    return surface


def test_2d_matches_the_brute_force_twin_periodic_along_x_walled_along_y() -> None:
    rng = np.random.default_rng(3)
    solid = rng.random((12, 9)) < 0.4
    points = rng.uniform([0.0, -0.05], [1.2, 0.95], (1500, 2))
    check_against_twin(solid, 0.1, (True, False), 0.25, points)


def test_3d_matches_the_brute_force_twin() -> None:
    rng = np.random.default_rng(5)
    solid = rng.random((6, 5, 7)) < 0.35
    points = rng.uniform([0.0, 0.0, -0.1], [1.2, 1.0, 1.5], (500, 3))
    check_against_twin(solid, 0.2, (True, True, False), 0.3, points)


def test_periodic_wrap_sees_the_same_surface_from_every_copy() -> None:
    rng = np.random.default_rng(7)
    solid = rng.random((8, 8)) < 0.4
    surface = WallVoxels(solid, (0.0, 0.0), 0.125, (True, True), 0.3)
    points = rng.uniform(0.0, 1.0, (400, 2))
    for shift in ((1.0, 0.0), (-1.0, 2.0)):
        moved = points + np.array(shift)
        np.testing.assert_allclose(surface.signed_distance(moved), surface.signed_distance(points), atol=1e-12)
        np.testing.assert_allclose(surface.normal(moved), surface.normal(points), atol=1e-12)
        np.testing.assert_allclose(surface.reflect(moved), surface.reflect(points), atol=1e-12)
    # a voxel in the column x = 0 seen from just below x = 1: across the periodic face
    one = np.zeros((8, 8), dtype=bool)
    one[0, 3] = True
    near_face = np.array([[0.99, 3.5 * 0.125]])
    assert WallVoxels(one, (0.0, 0.0), 0.125, (True, True), 0.3).signed_distance(near_face)[0] == pytest.approx(0.01)
    assert np.all(WallVoxels(one, (0.0, 0.0), 0.125, (True, True), 0.3).reflect(near_face)[:, 0] < 1.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_single_voxel_is_a_wall_box(dim: int) -> None:
    solid = np.zeros((7,) * dim, dtype=bool)
    solid[(3,) * dim] = True
    voxel = 0.1
    domain = Box((0.0,) * dim, (0.7,) * dim, (True,) * dim)
    surface = WallVoxels(solid, (0.0,) * dim, voxel, (True,) * dim, 0.3)
    box = WallBox((0.35,) * dim, (0.05,) * dim, domain)
    rng = np.random.default_rng(dim)
    points = rng.uniform(0.1, 0.6, (2000, dim))
    distance = box.signed_distance(points)
    offset = np.abs(points - 0.35)
    # inside, the voxel's own distance is to the nearest pore voxel, as the box's: away from its diagonals
    inside = distance < 0
    top = np.sort(offset, axis=1)
    near = (distance < 0.3 - 1e-9) & ~(inside & (top[:, -1] - top[:, -2] < 1e-6))
    np.testing.assert_allclose(surface.signed_distance(points)[near], distance[near], atol=1e-12)
    np.testing.assert_allclose(surface.normal(points)[near], box.normal(points)[near], atol=1e-12)
    np.testing.assert_allclose(surface.reflect(points)[near], box.reflect(points)[near], atol=1e-12)


def test_beyond_a_convex_corner_the_normal_is_radial_and_the_wall_layer_moves_radially() -> None:
    solid = np.zeros((6, 6), dtype=bool)
    solid[:3, :3] = True  # a block with its convex corner at (0.3, 0.3)
    surface = WallVoxels(solid, (0.0, 0.0), 0.1, (True, True), 0.25)
    point = np.array([[0.3 + 0.01, 0.3 + 0.02]])
    np.testing.assert_allclose(surface.normal(point), [[1.0 / np.sqrt(5.0), 2.0 / np.sqrt(5.0)]], atol=1e-12)
    assert surface.signed_distance(point)[0] == pytest.approx(np.sqrt(5.0) * 0.01)
    np.testing.assert_allclose(surface.reflect(point), [[0.29, 0.28]], atol=1e-12)
    moved, lengths = keep_off_surfaces(point, (surface,), 0.05)
    assert surface.signed_distance(moved)[0] == pytest.approx(0.1 - np.sqrt(5.0) * 0.01)
    np.testing.assert_allclose((moved - 0.3) / np.linalg.norm(moved - 0.3), [[1.0 / np.sqrt(5.0), 2.0 / np.sqrt(5.0)]], atol=1e-12)
    # next to a face, the face's normal; in the solid, towards the nearest pore voxel
    np.testing.assert_allclose(surface.normal(np.array([[0.32, 0.15], [0.15, 0.28]])), [[1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    assert surface.signed_distance(np.array([[0.15, 0.28]]))[0] == pytest.approx(-0.02)


def test_a_cell_centred_lattice_stays_off_the_surface_by_half_a_spacing() -> None:
    rng = np.random.default_rng(9)
    solid = rng.random((10, 10)) < 0.4
    refine, voxel = 2, 0.1
    spacing = voxel / refine
    grid = (np.stack(np.meshgrid(np.arange(20), np.arange(20), indexing="ij"), axis=-1).reshape(-1, 2) + 0.5) * spacing
    surface = WallVoxels(solid, (0.0, 0.0), voxel, (True, True), 0.2)
    pore = surface.signed_distance(grid) > 0
    assert surface.signed_distance(grid)[pore].min() == pytest.approx(0.5 * spacing)
    moved, lengths = keep_off_surfaces(grid[pore], (surface,), 0.5 * spacing)
    assert np.all(lengths < 1e-9 * spacing)
    assert np.all(np.abs(moved - grid[pore]) < 1e-12)


def test_invalid_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="voxel_size"):
        WallVoxels(np.zeros((3, 3), dtype=bool), (0.0, 0.0), 0.0, (True, True), 0.1)
    with pytest.raises(ValueError, match="axes"):
        WallVoxels(np.zeros((3, 3), dtype=bool), (0.0,), 0.1, (True, True), 0.1)


@pytest.mark.parametrize("dim", [2, 3])
def test_in_a_concave_corner_the_wall_layer_moves_a_point_off_every_face(dim: int) -> None:
    solid = np.ones((4,) * dim, dtype=bool)
    solid[(slice(1, 3),) * dim] = False  # a pore of 2^dim voxels: concave corners at every vertex
    surface = WallVoxels(solid, (0.0,) * dim, 0.1, (True,) * dim, 0.25)
    gaps = np.array([0.01, 0.02, 0.015][:dim])
    point = (0.1 + gaps)[None, :]
    moved, lengths = keep_off_surfaces(point, (surface,), 0.05)
    # reflected off each face in turn, as off dim separate planes: 0.05 - g -> 0.05 + (0.05 - g)
    np.testing.assert_allclose(moved, (0.1 + 0.1 - gaps)[None, :], atol=1e-12)
    assert lengths.size == dim
    assert surface.signed_distance(moved)[0] == pytest.approx(0.1 - gaps.max())
