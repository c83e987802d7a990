"""The transport's pair geometry on a voxel staircase (ekflow.scenes.voxels.staircase_crossings).

References: a NumPy twin of the voxel traversal (dense sampling of each segment); and the
steady O₂ profile in a slit with reactive walls given as image rows, against the separable
solution: with walls a gap H apart, −(1/Pe) ∂c/∂n = Da c on both, the slowest mode is
cos(λ(y − y₀)), and with the closed end at x = 1 the section mean is c̄(x) ∝ cosh(λ(1 − x)), λ the
first root of λ tan(λH/2) = Pe Da (the Robin eigenvalue across the slit).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from ekflow.scenes._staircase_kernel import first_solid_crossing
from ekflow.scenes.discharge import transport_boundaries
from ekflow.scenes.voxels import voxel_geometry
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.transport import TransportModel


def _sampled_crossing(start, delta, labels, origin, size, periodic, samples=20000):
    """The first solid voxel along each segment by dense sampling: t to 1/samples, and its label."""
    t = np.linspace(0.0, 1.0, samples + 1)[1:]
    out_t, out_label = np.full(start.shape[0], np.inf), np.zeros(start.shape[0], dtype=np.int64)
    shape = np.array(labels.shape)
    for p in range(start.shape[0]):
        points = start[p] + t[:, None] * delta[p]
        cell = np.floor((points - origin) / size).astype(np.int64)
        inside = np.ones(t.size, dtype=bool)
        for a in range(cell.shape[1]):
            if periodic[a]:
                cell[:, a] %= shape[a]
            else:
                inside &= (cell[:, a] >= 0) & (cell[:, a] < shape[a])
        label = np.full(t.size, -1)
        label[inside] = labels[tuple(cell[inside].T)]
        hit = np.flatnonzero(label != 0)
        if hit.size:
            out_t[p], out_label[p] = t[hit[0]], label[hit[0]]
    return out_t, out_label


@pytest.mark.parametrize("dim", [2, 3])
def test_voxel_traversal_matches_dense_sampling(dim: int) -> None:
    rng = np.random.default_rng(dim)
    labels = (rng.random((6,) * dim) < 0.35).astype(np.int64) * rng.integers(1, 3, (6,) * dim)
    labels[(0,) * dim] = 0
    periodic = np.array([False] + [True] * (dim - 1))
    origin, size = np.zeros(dim), 0.5
    start = np.full((200, dim), 0.25) + 1e-3 * rng.random((200, dim))  # inside the pore voxel 0
    delta = rng.normal(size=(200, dim)) * 1.5
    t, _, label = first_solid_crossing(start, delta, labels, origin, size, periodic)
    expected_t, expected_label = _sampled_crossing(start, delta, labels, origin, size, periodic)
    found = np.isfinite(expected_t)
    np.testing.assert_array_equal(np.isfinite(t), found)
    np.testing.assert_allclose(t[found], expected_t[found], atol=1.5e-4)
    np.testing.assert_array_equal(label[found], expected_label[found])


def _slit_decay(pore_rows: int, da: float, peclet: float = 1.0) -> tuple[float, float]:
    """(fitted λ, analytic λ) of the steady O₂ in a slit image: reservoir at x = 0, closed at x = 1, reactive rows above and below."""
    n_x = 2 * pore_rows
    labels = np.ones((pore_rows + 6, n_x), dtype=np.uint8)
    labels[3 : 3 + pore_rows] = 0
    size = 1.0 / n_x
    kernel = KERNELS["wendland_c2"]
    geometry = voxel_geometry(labels, 1, size, (True, False), kernel.support * size + 1e-9 * size)
    stencil = Stencil.build(geometry.points, geometry.volume, geometry.box, size, kernel)
    model = TransportModel(stencil, transport_boundaries(geometry, 1.0, da, 1.0), peclet)
    c = model.steady()
    x = geometry.points[geometry.fluid, 0]
    columns = np.unique(np.round(x / size - 0.5).astype(int))
    mean = np.array([c[np.round(x / size - 0.5).astype(int) == k].mean() for k in columns])
    centres = (columns + 0.5) * size
    window = (centres > 0.5) & (centres < 0.95)  # past the inlet's higher modes (e^{-2πx/H})
    gap = pore_rows * size
    analytic = brentq(lambda lam: lam * math.tan(lam * gap / 2.0) - peclet * da, 1e-9, math.pi / gap - 1e-9)
    # c̄ ∝ cosh(λ(1 - x)): λ from the ratio of neighbouring columns, c̄_{k-1} + c̄_{k+1} = 2 cosh(λ dx) c̄_k
    ratio = (mean[:-2] + mean[2:]) / (2.0 * mean[1:-1])
    fitted = float(np.mean(np.arccosh(ratio[window[1:-1]])) / size)
    return fitted, analytic


@pytest.mark.parametrize("da", [0.1, 1.0, 10.0])
def test_reactive_slit_image_decays_at_the_robin_rate(da: float) -> None:
    """The staircase crossings of a plane wall give the Robin decay rate, converging with the rows across."""
    errors = []
    for rows in (8, 16):
        fitted, analytic = _slit_decay(rows, da)
        errors.append(abs(fitted / analytic - 1.0))
    assert errors[1] < 0.01 and errors[1] < 0.5 * errors[0], errors
