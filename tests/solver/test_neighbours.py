"""Cell-list neighbour search against cKDTree and a brute-force minimum-image reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

import solver.neighbours.cell_list as cell_list
from solver.box import Box
from solver.neighbours import NeighbourList, find_neighbours, find_neighbours_of


def pair_set(nl: NeighbourList) -> set[tuple[int, int]]:
    return set(zip(nl.row_of_pairs().tolist(), nl.indices.tolist()))


def both_ways(pairs: np.ndarray) -> set[tuple[int, int]]:
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return set(map(tuple, pairs.tolist())) | set(map(tuple, pairs[:, ::-1].tolist()))


def brute_force(points: np.ndarray, cutoff: float, box: Box | None) -> set[tuple[int, int]]:
    """All ordered pairs i != j with minimum-image distance < cutoff."""
    d = points[:, None, :] - points[None, :, :]
    if box is not None:
        for axis, periodic in enumerate(box.periodic):
            if periodic:
                length = box.lengths[axis]
                d[..., axis] -= length * np.round(d[..., axis] / length)
    r = np.sqrt((d**2).sum(axis=-1))
    mask = r < cutoff
    np.fill_diagonal(mask, False)
    return set(map(tuple, np.argwhere(mask).tolist()))


def minimum_image(d: np.ndarray, box: Box | None) -> np.ndarray:
    d = d.copy()
    if box is not None:
        for axis, periodic in enumerate(box.periodic):
            if periodic:
                length = box.lengths[axis]
                d[:, axis] -= length * np.round(d[:, axis] / length)
    return d


def check_structure(nl: NeighbourList, points: np.ndarray, box: Box | None) -> None:
    """Types, shapes, sorted rows, no self pairs, symmetry, dx and r consistent with positions."""
    n, dim = points.shape
    assert nl.indptr.dtype == np.int64 and nl.indices.dtype == np.int64
    assert nl.dx.dtype == np.float64 and nl.r.dtype == np.float64
    assert nl.indptr.shape == (n + 1,) and nl.indptr[0] == 0 and nl.indptr[-1] == nl.n_pairs
    assert nl.dx.shape == (nl.n_pairs, dim) and nl.r.shape == (nl.n_pairs,)
    assert nl.n_particles == n and nl.dim == dim
    rows = nl.row_of_pairs()
    assert rows.dtype == np.int64 and rows.shape == (nl.n_pairs,)
    assert np.all(rows != nl.indices)
    # Strictly ascending within rows: sorted and free of duplicates.
    same_row = rows[1:] == rows[:-1]
    assert np.all(np.diff(nl.indices)[same_row] > 0)
    pairs = pair_set(nl)
    assert len(pairs) == nl.n_pairs
    assert pairs == {(j, i) for i, j in pairs}
    expected_dx = minimum_image(points[rows] - points[nl.indices], box)
    np.testing.assert_allclose(nl.dx, expected_dx, rtol=0, atol=1e-12)
    np.testing.assert_allclose(nl.r, np.linalg.norm(nl.dx, axis=1), rtol=1e-14, atol=0)
    assert np.all(nl.r < nl.cutoff) and np.all(nl.r >= 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_matches_ckdtree_without_periodicity(dim: int) -> None:
    rng = np.random.default_rng(10 + dim)
    points = rng.uniform(-1.0, 2.0, size=(600, dim))
    cutoff = 0.35 if dim == 2 else 0.5
    nl = find_neighbours(points, cutoff)
    check_structure(nl, points, None)
    assert pair_set(nl) == both_ways(cKDTree(points).query_pairs(cutoff, output_type="ndarray"))


@pytest.mark.parametrize("dim", [2, 3])
def test_matches_ckdtree_fully_periodic(dim: int) -> None:
    rng = np.random.default_rng(20 + dim)
    lower = np.array([-1.0, 2.0, 0.5])[:dim]
    lengths = np.array([2.0, 1.5, 1.0])[:dim]
    box = Box(tuple(lower), tuple(lower + lengths), (True,) * dim)
    points = lower + rng.random((500, dim)) * lengths
    cutoff = 0.3
    nl = find_neighbours(points, cutoff, box)
    check_structure(nl, points, box)
    tree = cKDTree(points - lower, boxsize=lengths)
    assert pair_set(nl) == both_ways(tree.query_pairs(cutoff, output_type="ndarray"))


@pytest.mark.parametrize(
    "periodic", [(True, False), (False, True), (False, True, False), (True, False, True)]
)
def test_partially_periodic_matches_brute_force(periodic: tuple[bool, ...]) -> None:
    dim = len(periodic)
    rng = np.random.default_rng(sum(p << a for a, p in enumerate(periodic)))
    box = Box((0.0,) * dim, (1.0, 1.4, 0.9)[:dim], periodic)
    points = rng.random((400, dim)) * box.lengths
    cutoff = 0.2 if dim == 2 else 0.3
    nl = find_neighbours(points, cutoff, box)
    check_structure(nl, points, box)
    assert pair_set(nl) == brute_force(points, cutoff, box)


@pytest.mark.parametrize("periodic", [(False, False), (True, True), (True, False), (False, True, False), (True, True, True)])
def test_rows_alone_match_the_cell_list(periodic: tuple[bool, ...]) -> None:
    """find_neighbours_of (a k-d tree query for some rows) gives those rows of find_neighbours, pair for pair."""
    dim = len(periodic)
    rng = np.random.default_rng(7 + dim)
    box = Box((0.0,) * dim, (1.0, 1.4, 0.9)[:dim], periodic)
    points = rng.random((400, dim)) * box.lengths
    points[:, ~np.array(periodic)] += rng.uniform(-0.3, 0.3, (400, int((~np.array(periodic)).sum())))  # beyond a walled face
    cutoff = 0.2 if dim == 2 else 0.3
    everyone = find_neighbours(points, cutoff, box)
    rows = np.array([0, 3, 17, 250, 399])
    some = find_neighbours_of(points, rows, cutoff, box)
    assert some.n_particles == rows.size
    for k, i in enumerate(rows):
        mine, theirs = slice(some.indptr[k], some.indptr[k + 1]), slice(everyone.indptr[i], everyone.indptr[i + 1])
        np.testing.assert_array_equal(some.indices[mine], everyone.indices[theirs])
        np.testing.assert_allclose(some.dx[mine], everyone.dx[theirs], atol=1e-12)
        np.testing.assert_allclose(some.r[mine], everyone.r[theirs], atol=1e-12)


def test_points_outside_the_box() -> None:
    """Periodic axes wrap stray points; non-periodic axes may extend beyond the box."""
    rng = np.random.default_rng(3)
    box = Box((0.0, 0.0), (1.0, 1.0), (True, False))
    points = np.column_stack([rng.uniform(-3.0, 4.0, 300), rng.uniform(-0.5, 1.5, 300)])
    nl = find_neighbours(points, 0.15, box)
    wrapped = box.wrap(points)
    check_structure(nl, wrapped, box)
    assert pair_set(nl) == brute_force(wrapped, 0.15, box)


@pytest.mark.parametrize("dim", [2, 3])
def test_few_cells_per_periodic_axis_have_no_duplicates(dim: int) -> None:
    """A cutoff just under L/2 leaves a stencil that would wrap onto itself."""
    rng = np.random.default_rng(4)
    box = Box.periodic_cube(1.0, dim)
    points = rng.random((12, dim))
    cutoff = 0.5 * (1.0 - 1e-9)
    nl = find_neighbours(points, cutoff, box)
    check_structure(nl, points, box)
    assert pair_set(nl) == brute_force(points, cutoff, box)


@pytest.mark.parametrize("cells", [1, 2])
def test_one_and_two_cells_per_periodic_axis(monkeypatch: pytest.MonkeyPatch, cells: int) -> None:
    """Force the grid down to 1 or 2 cells per axis; every pair must still appear once."""
    monkeypatch.setattr(cell_list, "_REACH", 1)
    if cells == 1:
        monkeypatch.setattr(cell_list, "_MIN_CELL_BUDGET", 1)
        monkeypatch.setattr(cell_list, "_MAX_CELLS_PER_PARTICLE", 0)
    rng = np.random.default_rng(5)
    box = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (True, True, False))
    points = rng.random((30, 3))
    cutoff = 0.49
    _, _, n_cells, _, _ = cell_list._grid(points, cutoff, box)
    assert n_cells.tolist()[:2] == [cells, cells]
    nl = find_neighbours(points, cutoff, box)
    check_structure(nl, points, box)
    assert pair_set(nl) == brute_force(points, cutoff, box)


def test_coincident_particles_are_neighbours() -> None:
    points = np.array([[0.1, 0.2], [0.1, 0.2], [0.5, 0.5], [0.1, 0.2], [0.9, 0.9]])
    nl = find_neighbours(points, 0.1)
    check_structure(nl, points, None)
    assert pair_set(nl) == {(0, 1), (1, 0), (0, 3), (3, 0), (1, 3), (3, 1)}
    assert np.all(nl.r == 0.0)


def test_strict_cutoff_and_lattice_input() -> None:
    """On a unit lattice, pairs at exactly the cutoff distance are excluded."""
    grid = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0), indexing="ij"), -1).reshape(-1, 2)
    nl = find_neighbours(grid, 1.0)
    assert nl.n_pairs == 0
    nl = find_neighbours(grid, 1.0 + 1e-9)
    check_structure(nl, grid, None)
    assert nl.n_pairs == 2 * (5 * 5 + 6 * 4)


def test_large_rows_and_integer_points() -> None:
    """Rows long enough for the bucket sort, and integer coordinates accepted."""
    rng = np.random.default_rng(6)
    points = rng.integers(0, 40, size=(800, 3))
    nl = find_neighbours(points, 12.0)
    assert nl.n_pairs / len(points) > 40
    check_structure(nl, points.astype(float), None)
    tree = cKDTree(points.astype(float))
    reference = both_ways(tree.query_pairs(12.0 - 1e-9, output_type="ndarray"))
    assert pair_set(nl) == reference


def test_empty_and_single_particle() -> None:
    for n in (0, 1):
        nl = find_neighbours(np.zeros((n, 3)), 0.1, Box.periodic_cube(1.0, 3))
        assert nl.n_particles == n and nl.n_pairs == 0 and nl.dx.shape == (0, 3)
        assert nl.indptr.tolist() == [0] * (n + 1)


@pytest.mark.parametrize(
    ("points", "cutoff", "box", "name"),
    [
        (np.zeros((5, 4)), 0.1, None, "points"),
        (np.zeros(5), 0.1, None, "points"),
        (np.array([[0.0, np.nan]]), 0.1, None, "points"),
        (np.array([["a", "b"]]), 0.1, None, "points"),
        (np.zeros((3, 2)), 0.0, None, "cutoff"),
        (np.zeros((3, 2)), -1.0, None, "cutoff"),
        (np.zeros((3, 2)), float("inf"), None, "cutoff"),
        (np.zeros((3, 2)), float("nan"), None, "cutoff"),
        (np.zeros((3, 2)), "0.1", None, "cutoff"),
        (np.zeros((3, 2)), 0.5, Box.periodic_cube(1.0, 2), "cutoff"),
        (np.zeros((3, 2)), 0.1, Box.periodic_cube(1.0, 3), "box"),
        (np.zeros((3, 2)), 0.1, "box", "box"),
    ],
)
def test_bad_input_raises(points: np.ndarray, cutoff: float, box: Box | None, name: str) -> None:
    with pytest.raises(ValueError, match=name) as info:
        find_neighbours(points, cutoff, box)
    assert "\n" not in str(info.value)


def test_cutoff_limit_is_named() -> None:
    box = Box((0.0, 0.0), (4.0, 1.0), (False, True))
    with pytest.raises(ValueError, match=r"cutoff must be < half .*\(0\.5\)"):
        find_neighbours(np.zeros((2, 2)), 0.5, box)
    # Along a non-periodic axis any cutoff is fine.
    assert find_neighbours(np.zeros((2, 2)), 0.49, box).n_pairs == 2
