"""The compiled assembly of the flow operators (solver.flow._assembly_kernels) against a NumPy twin.

Reference: the pair rules of :mod:`solver.flow.boundaries`, written here with masks and
scipy's COO summation: a fluid pair (i, j) is the entry (i, j); a wall pair adds β_ij w_ij to
the velocity diagonal and β_ij w_ij u_w(j) to the affine part, and is the pressure entry
(i, s_j) at its mirror s_j (or drops out without mirrors); each diagonal is minus its row's
(β-scaled) pair sum.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from ekflow.scenes.geometry import walled_lattice, wall_layers
from solver.box import Box
from solver.flow import FlowModel, Walls
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators
from solver.operators.assembly import pair_matrix
from solver.particles import make_particles


def numpy_twin(stencil: Stencil, family: str, walls: Walls | None):
    """(pressure matrices, velocity matrices, Laplacian wall part, gradient wall part): [Laplacian, ∂_0, ..., ∂_dim-1]."""
    operators = make_operators(stencil, family, None if walls is None else walls.fluid)
    stencil = operators.stencil  # widened where a fluid row needed more neighbours
    n_all, dim = stencil.n_particles, stencil.dim
    fluid = np.ones(n_all, dtype=bool) if walls is None else walls.fluid
    number = np.full(n_all, -1)
    number[fluid] = np.arange(fluid.sum())
    n = int(fluid.sum())
    rows_all = stencil.neighbours.row_of_pairs()
    keep = fluid[rows_all]
    rows, columns = rows_all[keep], stencil.neighbours.indices[keep]
    weights = np.column_stack([operators.laplacian_weights[keep], operators.gradient_weights[keep]])
    to_fluid = fluid[columns]
    beta = np.ones(rows.shape[0])
    if walls is not None:
        beta[~to_fluid] = walls.extrapolation_factor(rows[~to_fluid], columns[~to_fluid])

    def row_sum(values, mask):
        return np.bincount(number[rows[mask]], values[mask], minlength=n)

    if walls is not None and walls.pressure_source is not None:
        pressure_columns = np.where(to_fluid, number[columns], number[walls.pressure_source[columns]])
        pressure_pairs = np.ones(rows.shape[0], dtype=bool)
    else:
        pressure_columns, pressure_pairs = number[columns], to_fluid
    pressure = [
        pair_matrix(number[rows[pressure_pairs]], pressure_columns[pressure_pairs], w[pressure_pairs], -row_sum(w, pressure_pairs), n)
        for w in weights.T
    ]
    velocity = [
        pair_matrix(number[rows[to_fluid]], number[columns[to_fluid]], w[to_fluid], -row_sum(w, to_fluid) - row_sum(beta * w, ~to_fluid), n)
        for w in weights.T
    ]
    wall_velocity = np.zeros((n_all, dim)) if walls is None else walls.wall_velocity
    scaled = (beta[:, None] * weights)[~to_fluid]
    i_w, u_w = number[rows[~to_fluid]], wall_velocity[columns[~to_fluid]]
    laplacian_part = np.stack([np.bincount(i_w, scaled[:, 0] * u_w[:, c], minlength=n) for c in range(dim)], axis=1)
    gradient_part = np.stack(
        [np.stack([np.bincount(i_w, scaled[:, 1 + a] * u_w[:, c], minlength=n) for c in range(dim)], axis=1) for a in range(dim)]
    )
    return pressure, velocity, laplacian_part, gradient_part


def _model_matrices(model: FlowModel, stacked) -> list[sp.csr_matrix]:
    indptr, indices, n = stacked._signed
    return [sp.csr_matrix((values, indices, indptr), shape=(n, n)) for values in [stacked.laplacian, *stacked.gradient.T]]


def _channel(mirrors: bool, lid_speed: float):
    """A 2D lattice between walls at y = 0 and 1 (the top one moving at ``lid_speed``), periodic along x."""
    lattice = walled_lattice((8, 10), 0.1, (False, True), wall_layers(2.0))
    velocity = np.zeros_like(lattice.points)
    velocity[(~lattice.fluid) & (lattice.points[:, 1] > 0.5), 0] = lid_speed
    walls = Walls(lattice.fluid, lattice.wall_distance, velocity, lattice.mirror if mirrors else None, beta_max=3.0)
    return Stencil.build(lattice.points, np.full(lattice.points.shape[0], 0.01), lattice.box, 0.1, KERNELS["wendland_c2"]), walls


def _cavity_sides():
    """A 2D cavity of four wall planes with a moving lid, the walls' sides given (β through each wall particle's own side)."""
    from solver.flow.lagrangian import WallPlane

    lattice = walled_lattice((8, 8), 0.125, (True, True), wall_layers(2.0))
    points = lattice.points
    sides = (WallPlane(0, 0.0, 1.0), WallPlane(0, 1.0, -1.0), WallPlane(1, 0.0, 1.0), WallPlane(1, 1.0, -1.0))
    signed = np.stack([side.signed_distance(points) for side in sides], axis=1)
    wall = ~lattice.fluid
    depth = np.where(signed < 0, -signed, np.inf)
    side_distance = np.where(lattice.fluid[:, None], signed, np.where(np.isfinite(depth), depth, 1.0))
    wall_side = np.where(wall, np.argmin(depth, axis=1), 0)
    velocity = np.zeros_like(points)
    velocity[wall & (points[:, 1] > 1) & (points[:, 0] > 0) & (points[:, 0] < 1), 0] = 1.0
    walls = Walls(lattice.fluid, lattice.wall_distance, velocity, lattice.mirror, 3.0, side_distance, wall_side)
    return Stencil.build(points, np.full(points.shape[0], 0.125**2), lattice.box, 0.2, KERNELS["wendland_c2"]), walls


def _periodic_box():
    """A perturbed 3D periodic box without walls."""
    box = Box((0.0,) * 3, (1.0,) * 3, (True,) * 3)
    particles = make_particles("perturbed", box, 6, noise=0.2, seed=1)
    return Stencil.build(particles.points, particles.volume, box, 1.2 / 6, KERNELS["wendland_c2"]), None


CASES = {
    "walls with mirrors": lambda: _channel(True, 0.0),
    "walls without mirrors": lambda: _channel(False, 0.0),
    "moving wall": lambda: _channel(True, 1.0),
    "cavity of four sides": _cavity_sides,
    "periodic 3D": _periodic_box,
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("family", ["standard", "corrected"])
def test_compiled_assembly_matches_numpy_twin(case: str, family: str) -> None:
    stencil, walls = CASES[case]()
    model = FlowModel(stencil, 1.0, family, walls=walls)
    pressure, velocity, laplacian_part, gradient_part = numpy_twin(stencil, family, walls)
    for name, compiled, reference in (("pressure", _model_matrices(model, model._pressure), pressure), ("velocity", _model_matrices(model, model._velocity), velocity)):
        for component, (a, b) in enumerate(zip(compiled, reference)):
            scale = abs(b).max()
            assert abs(a - b).max() <= 1e-13 * scale, (name, component)
            assert a.has_sorted_indices
    np.testing.assert_allclose(model.laplacian_wall_part, laplacian_part, rtol=0, atol=1e-12 * max(1.0, abs(laplacian_part).max()))
    np.testing.assert_allclose(np.stack(model.gradient_wall_part), gradient_part, rtol=0, atol=1e-12 * max(1.0, abs(gradient_part).max()))
    if case in ("moving wall", "cavity of four sides"):
        assert abs(laplacian_part).max() > 0  # the affine part is exercised
    if case == "walls with mirrors":
        # a mirror that is also a neighbour: repeated columns were summed
        fluid_pairs = int(np.diff(stencil.neighbours.indptr)[walls.fluid].sum())
        assert model._pressure.indices.size < fluid_pairs + model.n_fluid


def test_strong_regions_match_scipy_connected_components() -> None:
    """The compiled union–find against scipy.sparse.csgraph on a random graph with weak links dropped by hand."""
    from scipy.sparse.csgraph import connected_components

    from solver.flow._assembly_kernels import strong_regions

    rng = np.random.default_rng(4)
    n = 400
    rows, columns = rng.integers(0, n, 500), rng.integers(0, n, 500)  # sparse enough for many regions
    values = rng.choice([1.0, 1e-4], size=500)
    matrix = pair_matrix(rows, columns, -values, np.full(n, 3.0), n)
    matrix.sum_duplicates()
    count, region = strong_regions(matrix.indptr, matrix.indices, matrix.data, 1e-2)
    coo = matrix.tocoo()
    strong = np.abs(coo.data) >= 1e-2 * 3.0
    graph = sp.csr_matrix((np.ones(int(strong.sum())), (coo.row[strong], coo.col[strong])), shape=(n, n))
    expected_count, expected = connected_components(graph, directed=True, connection="weak")
    assert count == expected_count > 10
    # the same partition: each compiled region is one scipy region and vice versa
    pairs = np.unique(np.stack([region, expected], axis=1), axis=0)
    assert pairs.shape[0] == count


def test_largest_asymmetry_matches_scipy() -> None:
    """max|A - Aᵀ| compiled (binary search of the transposed entry) against scipy."""
    from solver.flow._assembly_kernels import largest_asymmetry

    rng = np.random.default_rng(5)
    n = 60
    matrix = sp.random(n, n, density=0.1, random_state=rng, format="csr")
    symmetric = (matrix + matrix.T).tocsr()
    symmetric.sort_indices()
    assert largest_asymmetry(symmetric.indptr, symmetric.indices, symmetric.data) == 0.0
    matrix.sort_indices()
    assert largest_asymmetry(matrix.indptr, matrix.indices, matrix.data) == pytest.approx(abs(matrix - matrix.T).max(), rel=0, abs=0)
