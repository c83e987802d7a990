"""The Lagrangian frame's curved wall surface: WallCylinder, and the frame around one.

Exact statements checked: for the circle |x - c| = R in the periodic unit cell, with
m(x - c) the minimum image of x - c and r = |m(x - c)|,

    signed_distance(x) = r - R,  normal(x) = m(x - c)/r,  reflect(x) = c + n (2R - r) (wrapped),

so that a point at distance d inside maps to distance d outside along the same normal and
reflecting twice gives the point back. The lattice of the cylinder_lattice scene (a cylinder
of solid fraction c at the centre of the unit cell) is the independent reference for the
frame's recomputed distances and pressure mirrors (brute force over the minimum images).
"""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from solver.box import Box
from solver.flow import Walls
from solver.flow.lagrangian import LagrangianFrame, WallCylinder, WallPlane
from solver.flow.shifting import PAIRING_WEIGHT, concentration_gradient
from solver.flow.shifting import settle
from solver.particles import make_particles

CELL = Box.periodic_cube(1.0, 2)


def test_signed_distance_and_normal() -> None:
    cylinder = WallCylinder((0.5, 0.5), 0.2, CELL)
    points = np.array([[0.9, 0.5], [0.5, 0.6], [0.5, 0.5], [0.5 + 0.3 * math.cos(1.0), 0.5 + 0.3 * math.sin(1.0)]])
    np.testing.assert_allclose(cylinder.signed_distance(points), [0.2, -0.1, -0.2, 0.1], atol=1e-15)
    normal = cylinder.normal(points)
    np.testing.assert_allclose(normal, [[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [math.cos(1.0), math.sin(1.0)]], atol=1e-15)
    rng = np.random.default_rng(3)
    np.testing.assert_allclose(np.sqrt((cylinder.normal(rng.uniform(0, 1, (200, 2))) ** 2).sum(axis=1)), 1.0, rtol=1e-14)


def test_minimum_image_across_the_periodic_boundary() -> None:
    # a cylinder near the corner is seen whole from the opposite faces of the cell
    cylinder = WallCylinder((0.05, 0.95), 0.2, CELL)
    points = np.array([[0.95, 0.95], [0.05, 0.05], [0.95, 0.05], [0.55, 0.95]])
    np.testing.assert_allclose(cylinder.signed_distance(points), [-0.1, -0.1, math.hypot(0.1, 0.1) - 0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(cylinder.normal(points[:3]), [[-1.0, 0.0], [0.0, 1.0], [-math.sqrt(0.5), math.sqrt(0.5)]], atol=1e-15)
    # without the box the same points are far from it
    assert WallCylinder((0.05, 0.95), 0.2).signed_distance(points[:1])[0] == pytest.approx(0.7)
    # the image of a point 0.1 inside, across the x face, is 0.1 outside on the same side, wrapped
    np.testing.assert_allclose(cylinder.reflect(points[:1]), [[0.75, 0.95]], atol=1e-15)


def test_reflection_maps_inside_to_outside_and_back() -> None:
    cylinder = WallCylinder((0.1, 0.5), 0.25, CELL)
    rng = np.random.default_rng(4)
    angle, depth = rng.uniform(0, 2 * np.pi, 500), rng.uniform(0.0, 0.25, 500)
    inside = CELL.wrap(np.array(cylinder.center) + (0.25 - depth)[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1))
    image = cylinder.reflect(inside)
    assert np.all(image >= 0.0) and np.all(image < 1.0)
    np.testing.assert_allclose(cylinder.signed_distance(inside), -depth, atol=1e-14)
    np.testing.assert_allclose(cylinder.signed_distance(image), depth, atol=1e-14)
    np.testing.assert_allclose(cylinder.normal(image), cylinder.normal(inside), atol=1e-12)
    back = cylinder.reflect(image) - inside
    back -= np.round(back)  # equal up to a period where the point sits at a face
    np.testing.assert_allclose(back, 0.0, atol=1e-14)


def test_invalid_cylinders_are_refused() -> None:
    with pytest.raises(ValueError, match="radius"):
        WallCylinder((0.5, 0.5), 0.0)
    with pytest.raises(ValueError, match="two coordinates"):
        WallCylinder((0.5,), 0.2)
    with pytest.raises(ValueError, match="as many axes"):
        WallCylinder((0.5, 0.5, 0.5), 0.2, CELL)  # a sphere needs a 3D box (tests/solver/test_wall_sphere.py)
    with pytest.raises(ValueError, match="diameter"):
        WallCylinder((0.5, 0.5), 0.5, CELL)


def test_a_plane_normal_is_the_fluid_side_axis() -> None:
    points = np.zeros((3, 2))
    np.testing.assert_array_equal(WallPlane(1, 0.0, 1.0).normal(points), [[0.0, 1.0]] * 3)
    np.testing.assert_array_equal(WallPlane(0, 1.0, -1.0).normal(points), [[-1.0, 0.0]] * 3)


def lattice_frame(nx: int, fraction: float, **options):
    """The cylinder_lattice scene's lattice, its solid particles as walls and a Lagrangian frame around the cylinder."""
    particles = make_particles("cartesian", CELL, nx)
    points, dx = particles.points, particles.spacing
    cylinder = WallCylinder((0.5, 0.5), math.sqrt(fraction / math.pi), CELL)
    distance = cylinder.signed_distance(points)
    fluid = distance > 1e-6 * dx
    image = cylinder.reflect(points)
    _, nearest = cKDTree(points[fluid], boxsize=1.0).query(image)
    mirror = np.where(fluid, np.arange(points.shape[0]), np.flatnonzero(fluid)[nearest])
    walls = Walls(fluid, np.maximum(np.abs(distance), 1e-6 * dx), np.zeros_like(points), mirror, beta_max=3.0)
    frame = LagrangianFrame(CELL, particles.volume, dx, "wendland_c2", 1.0, walls=walls, surfaces=(cylinder,), **options)
    return points, dx, cylinder, walls, frame


def test_a_fully_periodic_box_takes_a_cylinder_but_not_a_plane() -> None:
    points, dx, cylinder, walls, frame = lattice_frame(16, 0.1)
    assert frame.surfaces == (cylinder,)
    with pytest.raises(ValueError, match="non-periodic"):
        LagrangianFrame(CELL, frame.volume, dx, "wendland_c2", 1.0, walls=walls, planes=(WallPlane(1, 0.0, 1.0),))
    with pytest.raises(ValueError, match="together"):
        LagrangianFrame(CELL, frame.volume, dx, "wendland_c2", 1.0, surfaces=(cylinder,))


def test_wall_distances_and_mirrors_follow_the_moved_fluid() -> None:
    points, dx, cylinder, walls, frame = lattice_frame(24, 0.2)
    fluid = walls.fluid
    start = frame.walls_at(points)
    np.testing.assert_array_equal(start.pressure_source, walls.pressure_source)
    np.testing.assert_allclose(start.wall_distance[fluid], walls.wall_distance[fluid], atol=1e-15)
    rng = np.random.default_rng(5)
    moved = points.copy()
    moved[fluid] = CELL.wrap(moved[fluid] + rng.uniform(-0.3, 0.3, moved[fluid].shape) * dx)
    moved = np.where(fluid[:, None], moved, points)
    new = frame.walls_at(moved)
    np.testing.assert_array_equal(new.wall_distance[~fluid], walls.wall_distance[~fluid])
    centre = moved[fluid] - 0.5
    np.testing.assert_allclose(new.wall_distance[fluid], np.sqrt((centre**2).sum(axis=1)) - cylinder.radius, atol=1e-15)
    for j in np.flatnonzero(~fluid):
        offset = moved[j] - 0.5
        r = math.hypot(*offset)
        image = 0.5 + offset / r * (2 * cylinder.radius - r)
        d = moved[fluid] - image
        d -= np.round(d)
        assert new.pressure_source[j] == np.flatnonzero(fluid)[np.argmin((d**2).sum(axis=1))]
    assert not np.array_equal(new.pressure_source[~fluid], walls.pressure_source[~fluid])


def test_shifting_slides_along_the_cylinder_within_a_kernel_support() -> None:
    points, dx, cylinder, walls, frame = lattice_frame(24, 0.2, wall_shift="slide")
    fluid = walls.fluid
    rng = np.random.default_rng(6)
    moved = points.copy()
    moved[fluid] = CELL.wrap(moved[fluid] + rng.uniform(-0.25, 0.25, moved[fluid].shape) * dx)
    configuration = frame.configuration(moved)
    shift = frame.shift(configuration, np.ones((int(fluid.sum()), 2)), 0.5 * dx)
    x = moved[fluid]
    normal_part = (shift * cylinder.normal(x)).sum(axis=1)
    tangent_part = shift[:, 0] * cylinder.normal(x)[:, 1] - shift[:, 1] * cylinder.normal(x)[:, 0]
    near = cylinder.signed_distance(x) < frame.support
    assert near.sum() > 20
    np.testing.assert_allclose(normal_part[near], 0.0, atol=1e-17)
    assert np.abs(tangent_part[near]).max() > 1e-3 * dx
    # further away the shift is the plain Lind shift, normal component included
    assert np.abs(normal_part[~near]).max() > 1e-3 * dx
    assert np.sqrt((shift**2).sum(axis=1)).max() <= 0.2 * dx + 1e-15


def test_the_lattice_at_rest_stays_at_rest() -> None:
    points, _, _, walls, frame = lattice_frame(16, 0.1, wall_layer=0.0)
    n = int(walls.fluid.sum())
    state = frame.start(points, np.zeros((n, 2)), np.zeros(n))
    new, _ = frame.step("implicit2", state, 0.02)
    assert np.abs(new.velocity).max() < 1e-12
    np.testing.assert_array_equal(new.positions, state.positions)


def test_a_settled_start_keeps_an_even_first_layer_off_the_surface_and_stays_at_rest() -> None:
    points, dx, cylinder, walls, frame = lattice_frame(24, 0.3)
    fluid = walls.fluid
    assert cylinder.signed_distance(points[fluid]).min() < 0.2 * dx  # the lattice leaves particles near the surface
    settled, last = settle(points, fluid, frame.volume, CELL, frame.h, "wendland_c2", frame.surfaces, frame.wall_layer, 100)
    np.testing.assert_array_equal(settled[~fluid], points[~fluid])
    distance = cylinder.signed_distance(settled[fluid])
    assert distance.min() >= 0.5 * dx * (1 - 1e-12)
    assert last < 0.05  # relaxed: the last sweep moved no particle by more than 0.05 dx
    # no two fluid particles of the first two layers closer than 0.6 spacings
    near = settled[fluid][distance < 1.5 * dx]
    gap, _ = cKDTree(CELL.wrap(settled[fluid]), boxsize=1.0).query(CELL.wrap(near), k=2)
    assert gap[:, 1].min() > 0.6 * dx
    n = int(fluid.sum())
    state = frame.start(settled, np.zeros((n, 2)), np.zeros(n))
    new, _ = frame.step("implicit2", state, 0.02)
    assert np.abs(new.velocity).max() < 1e-12 and frame.layer_moves == 0
    np.testing.assert_allclose(new.positions, state.positions, atol=1e-15)


def test_the_anti_pairing_term_acts_on_the_rows_within_a_support_of_the_surface() -> None:
    points, dx, cylinder, walls, frame = lattice_frame(24, 0.2, pairing=PAIRING_WEIGHT)
    fluid = walls.fluid
    rng = np.random.default_rng(8)
    moved = points.copy()
    moved[fluid] = CELL.wrap(moved[fluid] + rng.uniform(-0.25, 0.25, moved[fluid].shape) * dx)
    configuration = frame.configuration(moved)
    gradient = configuration.concentration_gradient()
    near = cylinder.signed_distance(moved[fluid]) < frame.support
    plain = concentration_gradient(configuration.stencil, fluid)
    paired = concentration_gradient(configuration.stencil, fluid, frame.spacing, frame.pairing)
    assert 20 < near.sum() < near.size
    np.testing.assert_array_equal(gradient[~near], plain[~near])
    np.testing.assert_allclose(gradient[near], paired[near], rtol=1e-12, atol=1e-12 * np.abs(paired).max())
    assert np.abs(gradient[near] - plain[near]).max() > 0.05 * np.abs(plain[near]).max()
    # the frame's default: the plain gradient everywhere
    np.testing.assert_array_equal(lattice_frame(24, 0.2)[-1].configuration(moved).concentration_gradient(), plain)
