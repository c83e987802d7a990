"""Solid bodies carved out of lattices by signed distance functions."""

import numpy as np
import pytest

from ekflow.scenes.geometry import walled_lattice
from ekflow.scenes.solids import box_distance, carve_solids, disc_distance, half_plane_distance, nearest_particles
from solver.box import Box


def test_box_distance_matches_the_euclidean_distance_outside_and_the_depth_inside():
    """Square [-1, 1]²: outside, the distance to the nearest point of the square; inside, minus the depth."""
    distance = box_distance((0.0, 0.0), (1.0, 1.0), (None, None))
    points = np.array([[2.0, 0.0], [2.0, 2.0], [0.5, 0.0], [0.0, 0.0], [-1.0, 0.3]])
    assert np.allclose(distance(points), [1.0, np.sqrt(2.0), -0.5, -1.0, 0.0])


def test_periodic_copies_are_seen_across_the_boundary():
    """A disc of radius 0.1 at (0, 0.5) in a cell periodic along x with period 1: (0.95, 0.5) is 0.05 from its centre."""
    distance = disc_distance((0.0, 0.5), 0.1, (1.0, None))
    assert distance(np.array([[0.95, 0.5]]))[0] == pytest.approx(-0.05)


def test_a_disc_in_a_periodic_lattice_mirrors_solid_particles_through_its_surface():
    """Every solid particle's mirror is the fluid particle nearest to x - 2 φ n, n = (x - c)/|x - c|."""
    nx = 32
    box = Box.periodic_cube(1.0, 2)
    index = np.stack(np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij"), axis=-1).reshape(-1, 2)
    points = (index + 0.5) / nx
    centre, radius = np.array([0.5, 0.5]), 0.2
    geometry = carve_solids(points, box, 1.0 / nx, [disc_distance(centre, radius, (1.0, 1.0))])
    r = np.sqrt(((points - centre) ** 2).sum(axis=1))
    assert np.array_equal(geometry.fluid, r > radius)
    assert np.allclose(geometry.surface_distance, np.abs(r - radius))
    solid = np.flatnonzero(~geometry.fluid)
    image = centre + (points[solid] - centre) / r[solid, None] * (2 * radius - r[solid])[:, None]
    mirrored = points[geometry.mirror[solid]]
    nearest = np.sqrt(((points[geometry.fluid][None, :, :] - image[:, None, :]) ** 2).sum(axis=2)).min(axis=1)
    assert np.allclose(np.sqrt(((mirrored - image) ** 2).sum(axis=1)), nearest)
    assert np.all(geometry.fluid[geometry.mirror])


def test_the_nearest_surface_labels_walls_and_blocks_and_the_far_solid_is_dropped():
    """Channel 0 < x < 1 with a block [0, 0.25]² at the left wall: labels follow the smaller distance."""
    nx = 16
    lattice = walled_lattice((nx, nx), 1.0 / nx, (True, False), 3)
    block = box_distance((0.0, 0.0), (0.25, 0.25), (None, 1.0))
    surfaces = [half_plane_distance(0, 0.0, True), half_plane_distance(0, 1.0, False), block]
    geometry = carve_solids(lattice.points, lattice.box, 1.0 / nx, surfaces)
    x, y = geometry.points.T
    in_block = (x < 0.25) & ((y < 0.25) | (y > 0.75))
    assert np.array_equal(geometry.fluid, (x > 0) & (x < 1) & ~in_block)
    assert np.all(geometry.surface[~geometry.fluid & (x > 1)] == 1)
    assert np.all(geometry.surface[~geometry.fluid & (x > 0) & (x < 0.25)] == 2)
    near = geometry.near_fluid(2.0 / nx)
    assert near.fluid.sum() == geometry.fluid.sum()
    assert np.all(near.surface_distance[~near.fluid] <= 2.0 / nx)
    assert np.allclose(near.points[near.mirror], geometry.points[geometry.mirror[geometry.fluid | (geometry.surface_distance <= 2.0 / nx)]])


def test_nearest_particles_wraps_only_periodic_axes():
    """Box periodic along x only: a query at x = 0.99 finds x = 0.01 across the boundary, not along y."""
    box = Box((0.0, 0.0), (1.0, 1.0), (True, False))
    points = np.array([[0.01, 0.5], [0.5, 0.02]])
    distance, index = nearest_particles(points, np.array([[0.99, 0.5], [0.5, 0.97]]), box)
    assert list(index) == [0, 0]
    assert distance[0] == pytest.approx(0.02)
