"""WallCylinder (solver/flow/surfaces.py) with three axes: a sphere |x - c| = R in a periodic cube.

Every statement is checked against a brute-force NumPy twin that knows nothing of the minimum
image: the sphere and its 26 copies one period away along every combination of axes are
visited, the nearest centre gives the distance r - R and the unit normal (x - c')/r, and the
image of a point lies on the segment through that copy's centre, c' + n (2R - r), wrapped into
the cube. The wall layer (solver/flow/shifting.py) moves a point too close to the sphere
radially onto d' = 2 d_min - d, in 3D as in 2D.
"""

import itertools

import numpy as np
import pytest

from solver.box import Box
from solver.flow.shifting import keep_off_surfaces
from solver.flow.surfaces import WallCylinder

CUBE = Box.periodic_cube(1.0, 3)
#: A sphere across three faces of the cube (the corner sphere of a bcc cell, shifted off the corner).
CENTER, RADIUS = np.array([0.1, 0.95, 0.5]), 0.3


def twin(points: np.ndarray, center: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(signed distance, outward normal, image) by brute force over the sphere's copies in the 27 cells around the cube."""
    best = np.full(points.shape[0], np.inf)
    nearest = np.zeros_like(points)
    for shift in itertools.product((-1.0, 0.0, 1.0), repeat=3):
        copy = center + np.array(shift)
        r = np.sqrt(((points - copy) ** 2).sum(axis=1))
        closer = r < best
        best[closer], nearest[closer] = r[closer], copy
    normal = (points - nearest) / best[:, None]
    image = np.mod(nearest + normal * (2.0 * radius - best)[:, None], 1.0)
    return best - radius, normal, image


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    """Points all over the cube and a shell around the sphere (none at its centre, where every direction is as near)."""
    rng = np.random.default_rng(13)
    direction = rng.normal(size=(3000, 3))
    direction /= np.sqrt((direction**2).sum(axis=1))[:, None]
    shell = CUBE.wrap(CENTER + rng.uniform(0.05, 0.45, 3000)[:, None] * direction)
    return np.vstack([rng.uniform(0.0, 1.0, (3000, 3)), shell])


def test_signed_distance_and_normal_match_the_brute_force_twin(points: np.ndarray) -> None:
    sphere = WallCylinder(tuple(CENTER), RADIUS, CUBE)
    distance, normal, _ = twin(points, CENTER, RADIUS)
    np.testing.assert_allclose(sphere.signed_distance(points), distance, atol=1e-14)
    np.testing.assert_allclose(sphere.normal(points), normal, atol=1e-12)
    np.testing.assert_allclose(np.sqrt((sphere.normal(points) ** 2).sum(axis=1)), 1.0, atol=1e-14)
    assert (distance < 0).sum() > 1000 and (distance > 0).sum() > 1000  # both sides are checked


def test_the_image_matches_the_twin_and_maps_inside_to_outside_and_back(points: np.ndarray) -> None:
    sphere = WallCylinder(tuple(CENTER), RADIUS, CUBE)
    distance, _, image = twin(points, CENTER, RADIUS)
    # within 0.15 of the surface, so that the image (r < 0.45) is nearer to this copy than to the next
    near = (distance < 0) & (distance > -0.15)
    inside = points[near]
    reflected = sphere.reflect(inside)
    difference = reflected - image[near]
    difference -= np.round(difference)  # equal up to a period where the image sits at a face
    np.testing.assert_allclose(difference, 0.0, atol=1e-12)
    assert np.all(reflected >= 0.0) and np.all(reflected < 1.0)
    np.testing.assert_allclose(sphere.signed_distance(reflected), -distance[near], atol=1e-12)
    back = sphere.reflect(reflected) - inside
    back -= np.round(back)
    np.testing.assert_allclose(back, 0.0, atol=1e-12)


def test_without_a_box_no_axis_wraps() -> None:
    # the point 0.1 across the x face from the centre is 0.8 from it without the periodic image
    point = np.array([[0.9, 0.95, 0.5]])
    assert WallCylinder(tuple(CENTER), RADIUS, CUBE).signed_distance(point)[0] == pytest.approx(0.2 - RADIUS)
    assert WallCylinder(tuple(CENTER), RADIUS).signed_distance(point)[0] == pytest.approx(0.8 - RADIUS)


def test_the_wall_layer_moves_a_point_radially_off_the_sphere(points: np.ndarray) -> None:
    sphere = WallCylinder(tuple(CENTER), RADIUS, CUBE)
    d_min = 0.02
    distance, normal, _ = twin(points, CENTER, RADIUS)
    moved, lengths = keep_off_surfaces(points, (sphere,), d_min)
    close = (distance > 0) & (distance < d_min)
    assert close.sum() > 10
    new_distance, new_normal, _ = twin(moved, CENTER, RADIUS)
    np.testing.assert_allclose(new_distance[close], 2 * d_min - distance[close], atol=1e-12)
    np.testing.assert_allclose(new_normal[close], normal[close], atol=1e-10)
    np.testing.assert_array_equal(moved[~close], points[~close])
    assert lengths.size == close.sum()


def test_invalid_spheres_are_refused() -> None:
    with pytest.raises(ValueError, match="two coordinates .* or three"):
        WallCylinder((0.5, 0.5, 0.5, 0.5), 0.2)
    with pytest.raises(ValueError, match="as many axes"):
        WallCylinder((0.5, 0.5, 0.5), 0.2, Box.periodic_cube(1.0, 2))
    with pytest.raises(ValueError, match="diameter"):
        WallCylinder((0.5, 0.5, 0.5), 0.5, CUBE)
