"""Particles of voxel images: distances to the staircase, mirrors, padding of walled sides."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ekflow.scenes.voxels import voxel_geometry, specific_surface


def brute_force_distance(point: np.ndarray, image_xyz: np.ndarray, voxel_size: float, solid_wanted: bool, periodic_length: np.ndarray) -> float:
    """Distance from ``point`` to the nearest voxel (as a box) of the wanted phase, every periodic copy tried."""
    best = np.inf
    for index in itertools.product(*[range(n) for n in image_xyz.shape]):
        if (image_xyz[index] != 0) != solid_wanted:
            continue
        low = np.array(index) * voxel_size
        for shift in itertools.product((-1, 0, 1), repeat=point.size):
            box_low = low + np.array(shift) * periodic_length
            closest = np.clip(point, box_low, box_low + voxel_size)
            best = min(best, float(np.linalg.norm(point - closest)))
    return best


@pytest.mark.parametrize("dim", [2, 3])
def test_distances_to_the_staircase_match_brute_force(dim) -> None:
    rng = np.random.default_rng(3)
    shape = (5,) * dim
    labels = (rng.random(shape) < 0.3).astype(np.uint8)
    labels[(0,) * dim] = 0
    voxel_size, refine = 0.2, 2
    reach = 0.2
    geometry = voxel_geometry(labels, refine, voxel_size, (False,) * dim, reach)
    image_xyz = np.transpose(labels)
    length = np.array(image_xyz.shape) * voxel_size
    for i in rng.choice(geometry.points.shape[0], 40, replace=False):
        point = geometry.points[i]
        exact = brute_force_distance(point, image_xyz, voxel_size, solid_wanted=bool(geometry.fluid[i]), periodic_length=length)
        if geometry.fluid[i]:
            assert geometry.surface_distance[i] == pytest.approx(min(exact, reach + geometry.spacing), abs=1e-12)
        else:
            assert exact <= reach + 1e-12
            assert geometry.surface_distance[i] == pytest.approx(exact, abs=1e-12)


def test_solid_particles_are_mirrored_into_the_pore_next_to_them() -> None:
    labels = np.zeros((6, 8), dtype=np.uint8)
    labels[:2] = 1  # a solid floor two voxels deep, pores above (y = rows 2..5)
    geometry = voxel_geometry(labels, 2, 1.0 / 8, (False, False), 0.25)
    solid = np.flatnonzero(~geometry.fluid)
    assert solid.size and np.all(geometry.fluid[geometry.mirror])
    # the floor's surface is y = 2/8 from below and y = 0 (periodic) from above
    surface = np.where(geometry.points[solid, 1] > 0.125, 0.25, 0.0)
    mirrored = geometry.points[geometry.mirror[solid], 1]
    expected = np.mod(2 * surface - geometry.points[solid, 1], 6 / 8)
    assert np.allclose(mirrored, expected)
    assert np.allclose(geometry.points[geometry.mirror[solid], 0], geometry.points[solid, 0])


def test_walled_sides_get_carbon_padding_deep_enough_for_the_kernel() -> None:
    labels = np.zeros((4, 6), dtype=np.uint8)
    geometry = voxel_geometry(labels, 2, 1.0 / 6, (False, True), 0.2)
    assert geometry.box.periodic == (True, False)
    below = geometry.points[:, 1] < 0
    assert np.all(~geometry.fluid[below]) and np.all(geometry.label[below] == 1)
    assert geometry.points[below, 1].min() < -0.2 + geometry.spacing
    assert np.all(geometry.fluid[(geometry.points[:, 1] > 0) & (geometry.points[:, 1] < 4 / 6)])


def test_specific_surface_counts_pore_solid_faces() -> None:
    labels = np.zeros((4, 4), dtype=np.uint8)
    labels[1, 1] = 1  # one solid voxel: 4 faces of side 1/4 in a unit square
    assert specific_surface(labels, 0.25, (False, False)) == pytest.approx(4 * 0.25)
    slit = np.zeros((4, 4), dtype=np.uint8)
    assert specific_surface(slit, 0.25, (True, False)) == pytest.approx(2.0)  # two walls of length 1


@pytest.mark.parametrize("dim, walled", [(2, (False, False)), (2, (True, False)), (3, (False, True, False))])
def test_relabelling_looks_again_only_near_the_change_and_equals_a_fresh_look(dim, walled) -> None:
    """relabel updates the particles near changed voxels; the result equals the phases of every particle on the new image."""
    from ekflow.scenes.voxels import _phases, relabel

    rng = np.random.default_rng(5)
    shape = (12,) * dim if dim == 2 else (8,) * dim
    labels = (rng.random(shape) < 0.35).astype(np.uint8)
    geometry = voxel_geometry(labels, 2, 1.0 / shape[0], walled, 2.6 / (2 * shape[0]))
    for step in range(3):
        pore = np.argwhere(labels == 0)
        for voxel in pore[rng.choice(len(pore), 2 + step, replace=False)]:
            labels[tuple(voxel)] = 2  # deposits grow
        updated = relabel(geometry, labels)
        fresh = _phases(updated.points, updated.padded, updated.box, updated.spacing, updated.voxel_size, updated.reach)
        assert np.array_equal(updated.fluid, fresh.fluid) and np.array_equal(updated.label, fresh.label)
        assert np.array_equal(updated.surface_distance, fresh.surface_distance)
        # the same mirror, or one as near to the particle's image (a tie the search breaks either way)
        images = _phases(updated.points, updated.padded, updated.box, updated.spacing, updated.voxel_size, updated.reach, mirrors=False).image_points
        solid = np.flatnonzero(~fresh.fluid)
        lengths, periodic = np.array(updated.box.lengths), np.array(updated.box.periodic)

        def gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            d = a - b
            d = np.where(periodic, d - lengths * np.round(d / lengths), d)
            return np.linalg.norm(d, axis=1)

        assert np.array_equal(updated.mirror[fresh.fluid], fresh.mirror[fresh.fluid])
        assert np.all(updated.fluid[updated.mirror[solid]])
        assert np.allclose(gap(images, updated.points[updated.mirror[solid]]), gap(images, updated.points[fresh.mirror[solid]]), rtol=0, atol=1e-12)
        geometry = updated
