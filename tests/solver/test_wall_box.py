"""WallBox (solver/flow/surfaces.py): an axis-aligned box's surface with convex corners, periodic along an axis.

Every statement is checked against a brute-force NumPy twin that knows nothing of clamping or
of the nearest face: the box's four edges (and their copies one period up and down) are
segments, the nearest point of the surface is the nearest of the points nearest on each
segment, a point is inside when it lies inside a copy of the rectangle, and the normal is
the unit vector from that nearest point, flipped inside. The reflection is x - 2 d n.
"""

import numpy as np
import pytest

from solver.box import Box
from solver.flow.shifting import keep_off_surfaces
from solver.flow.surfaces import WallBox

#: The corner block column of ek_corners: centred on the side wall x = 0 at y = 0, periodic along y.
DOMAIN = Box((-0.2, 0.0), (1.2, 1.0), (False, True))
CENTER, HALF = np.array([0.0, 0.0]), np.array([0.25, 0.25])


def twin(points: np.ndarray, center: np.ndarray, half: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(signed distance, outward normal) of ``points`` by brute force over the edges of the box and its copies along y."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    best = np.full(points.shape[0], np.inf)
    foot = np.zeros_like(points)
    inside = np.zeros(points.shape[0], dtype=bool)
    for shift in (-period, 0.0, period):
        origin = center + np.array([0.0, shift])
        inside |= np.all(np.abs(points - origin) <= half, axis=1)
        for k in range(4):
            a, b = origin + corners[k], origin + corners[(k + 1) % 4]
            t = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
            nearest = a + t[:, None] * (b - a)
            distance = np.sqrt(((points - nearest) ** 2).sum(axis=1))
            closer = distance < best
            best[closer], foot[closer] = distance[closer], nearest[closer]
    normal = (points - foot) / best[:, None]
    normal[inside] *= -1.0
    return np.where(inside, -best, best), normal


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    """Points all over the domain and around the box, none on the diagonals inside (where two faces are as near)."""
    rng = np.random.default_rng(11)
    points = np.vstack([rng.uniform([-0.2, 0.0], [1.2, 1.0], (3000, 2)), rng.uniform([-0.1, -0.4], [0.45, 0.4], (3000, 2))])
    offset = points - CENTER
    offset[:, 1] -= np.round(offset[:, 1])
    q = np.abs(offset) - HALF
    tie = np.all(q < 0, axis=1) & (np.abs(q[:, 0] - q[:, 1]) < 1e-6)
    return points[~tie]


def test_signed_distance_and_normal_match_the_brute_force_twin(points: np.ndarray) -> None:
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    distance, normal = twin(points, CENTER, HALF, 1.0)
    np.testing.assert_allclose(surface.signed_distance(points), distance, atol=1e-12)
    np.testing.assert_allclose(surface.normal(points), normal, atol=1e-9)
    np.testing.assert_allclose(np.sqrt((surface.normal(points) ** 2).sum(axis=1)), 1.0, atol=1e-12)


def test_reflection_is_the_point_through_the_nearest_surface_point_wrapped(points: np.ndarray) -> None:
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    distance, normal = twin(points, CENTER, HALF, 1.0)
    np.testing.assert_allclose(surface.reflect(points), DOMAIN.wrap(points - 2.0 * distance[:, None] * normal), atol=1e-12)


def test_inside_and_next_to_a_face_the_image_of_the_image_is_the_point() -> None:
    """Inside (the solid particles the frame mirrors) the image lies as far outside the nearest face; reflected back it is the point."""
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    points = np.array([[0.2, 0.1], [0.1, 0.22], [0.05, 0.9], [0.3, 0.1], [0.1, 0.7]])  # inside x3 (one across the join), outside x2
    image = surface.reflect(points)
    np.testing.assert_allclose(surface.signed_distance(image), -surface.signed_distance(points), atol=1e-12)
    np.testing.assert_allclose(surface.reflect(image), points, atol=1e-12)
    np.testing.assert_allclose(image[0], [0.3, 0.1])  # through the face x = 0.25
    np.testing.assert_allclose(image[2], [0.05, 0.6])  # through the face y = -0.25, seen as y = 0.75: across the join


def test_beyond_a_convex_corner_distance_and_normal_are_those_of_the_corner() -> None:
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    corner = np.array([0.25, 0.25])
    points = corner + np.array([[0.03, 0.04], [0.06, 0.08], [1e-3, 0.0], [0.0, 2e-3]])
    np.testing.assert_allclose(surface.signed_distance(points), [0.05, 0.1, 1e-3, 2e-3], atol=1e-15)
    np.testing.assert_allclose(surface.normal(points), [[0.6, 0.8], [0.6, 0.8], [1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    # the lower corner (0.25, -0.25) is seen at y = 0.75 through the periodic boundary
    np.testing.assert_allclose(surface.normal(np.array([[0.28, 0.71]])), [[0.6, -0.8]], atol=1e-12)
    # beyond a corner the image goes through the corner into the box
    np.testing.assert_allclose(surface.reflect(points[:1]), [corner - np.array([0.03, 0.04])], atol=1e-15)


def test_the_blocks_join_across_the_periodic_boundary_without_a_face() -> None:
    """x = 0.1 either side of y = 0 (≡ 1), nearer to the face x = 0.25 than to y = ±0.25: 0.15 inside, normal along x."""
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    y = np.array([0.91, 0.95, 0.99, 0.999999, 0.0, 1e-6, 0.01, 0.05, 0.09])
    points = np.stack([np.full_like(y, 0.1), y], axis=1)
    np.testing.assert_allclose(surface.signed_distance(points), -0.15, atol=1e-12)
    np.testing.assert_allclose(surface.normal(points), np.tile([1.0, 0.0], (y.size, 1)))
    image = surface.reflect(points)
    np.testing.assert_allclose(image[:, 0], 0.4, atol=1e-12)
    assert np.all((image[:, 1] >= 0.0) & (image[:, 1] < 1.0)), "images wrapped into the domain"
    # without the period the same box ends at y = 0.25 and does not reach y = 0.9
    assert WallBox(tuple(CENTER), tuple(HALF)).signed_distance(np.array([[0.1, 0.9]]))[0] == pytest.approx(0.65)


def test_the_wall_layer_moves_a_point_near_a_corner_radially_and_keeps_points_apart() -> None:
    """keep_off_surfaces with a box: beyond the corner to d' = 2 d_min - d along the direction from the corner; by a face along its normal."""
    surface = WallBox(tuple(CENTER), tuple(HALF), DOMAIN)
    rng = np.random.default_rng(3)
    points = np.array([0.25, 0.25]) + rng.uniform(-0.02, 0.05, (2000, 2))
    points = points[surface.signed_distance(points) > 0]
    d_min = 0.03
    moved, lengths = keep_off_surfaces(points, (surface,), d_min)
    before, after = surface.signed_distance(points), surface.signed_distance(moved)
    close = before < d_min
    np.testing.assert_allclose(after[close], 2 * d_min - before[close], atol=1e-12)
    np.testing.assert_allclose(surface.normal(moved[close]), surface.normal(points[close]), atol=1e-9)  # same nearest point
    np.testing.assert_array_equal(moved[~close], points[~close])
    assert after.min() >= d_min * (1 - 1e-12) and lengths.size == close.sum()
    gaps = np.sqrt(((moved[:, None, :] - moved[None, :, :]) ** 2).sum(axis=2)) + np.eye(moved.shape[0])
    assert gaps.min() > 0.0, "distinct points stay distinct"


def test_a_box_that_fills_a_periodic_axis_is_refused() -> None:
    with pytest.raises(ValueError, match="periodic"):
        WallBox((0.0, 0.0), (0.25, 0.5), DOMAIN)
    with pytest.raises(ValueError, match="half width"):
        WallBox((0.0, 0.0), (0.25, 0.0), DOMAIN)
