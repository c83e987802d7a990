"""Poisson–Boltzmann in w = tanh(ψ/4) (solver/electrostatics/tanh_form.py) on the Gouy–Chapman strip.

Reference: the exact half-slit solution ψ'' = κ² sinh ψ, ψ(0) = ζ, ψ'(1) = 0 from its first
integral (``solver.electrostatics.slit_potential``), which is within 1.8e-4 of Gouy–Chapman's
4 artanh(tanh(ζ/4) e^{-κx}) at κ = 10. Errors are the maximum over κx ≥ 0.3, relative to ζ,
as the gouy_chapman scene reports them; orders are least-squares slopes of log error against
log nx.
"""

from __future__ import annotations

import numpy as np
import pytest

from ekflow.scenes.gouy_chapman import ERROR_FROM, double_layer_strip
from solver.electrostatics import PoissonBoltzmann, slit_potential
from solver.electrostatics.tanh_form import source, source_derivative
from solver.electrostatics.models import make_model
from solver.kernels import KERNELS
from solver.operators import Stencil

KAPPA = 10.0
#: the second-order floor of the issue (observed order on nx 50 -> 200)
MIN_ORDER = 1.8


def strip_error(nx: int, zeta: float, variable: str) -> float:
    kernel = KERNELS["wendland_c2"]
    lattice, surfaces = double_layer_strip(nx, zeta, 1.0, kernel.support)
    points, dx = lattice.points, lattice.spacing
    stencil = Stencil.build(points, np.full(points.shape[0], dx * dx), lattice.box, dx, kernel)
    pb = PoissonBoltzmann(stencil, KAPPA, surfaces, variable=variable)
    psi, info = pb.solve()
    assert info.converged
    x = points[surfaces.electrolyte, 0]
    measured = KAPPA * x >= ERROR_FROM
    return float(np.abs(psi - slit_potential(1.0 - x, zeta, KAPPA, 1.0, pb.model))[measured].max()) / abs(zeta)


def order(nxs, errors) -> float:
    return float(-np.polyfit(np.log(nxs), np.log(errors), 1)[0])


@pytest.mark.parametrize("zeta", [4.0, 40.0, -40.0])
def test_within_a_thousandth_of_zeta_at_ten_particles_per_debye_length(zeta):
    assert strip_error(100, zeta, "tanh") <= 1e-3


def test_second_order_at_zeta_40():
    """tanh form: 5.5e-4, 1.1e-4, 3.1e-5 ζ; the potential form: 2.1e-2, 8.7e-3, 4.6e-3 ζ (first order)."""
    nxs = [50, 100, 200]
    assert order(nxs, [strip_error(nx, 40.0, "tanh") for nx in nxs]) >= MIN_ORDER
    assert order(nxs, [strip_error(nx, 40.0, "potential") for nx in nxs]) < 1.5


def test_source_derivative_is_the_derivative_of_the_source():
    """q'(w) against a central difference of q, for every charge model."""
    w = np.linspace(-0.99, 0.99, 41)
    step = 1e-6
    for name, nu in (("nonlinear", 0.0), ("debye_huckel", 0.0), ("bikerman", 0.3)):
        model = make_model(name, nu)
        difference = (source(model, w + step) - source(model, w - step)) / (2 * step)
        assert np.allclose(source_derivative(model, w), difference, rtol=1e-6, atol=1e-8)


def test_jacobian_matches_finite_differences():
    """J v against (F(w + s v) - F(w - s v)) / 2s on the strip at ζ = 10."""
    kernel = KERNELS["wendland_c2"]
    lattice, surfaces = double_layer_strip(20, 10.0, 1.0, kernel.support)
    points, dx = lattice.points, lattice.spacing
    stencil = Stencil.build(points, np.full(points.shape[0], dx * dx), lattice.box, dx, kernel)
    form = PoissonBoltzmann(stencil, KAPPA, surfaces, variable="tanh").tanh_form
    rng = np.random.default_rng(1)
    w = np.tanh(0.25 * rng.uniform(0.0, 8.0, form.laplacian.shape[0]))
    v = rng.standard_normal(w.shape)
    s = 1e-7
    difference = (form.residual(w + s * v) - form.residual(w - s * v)) / (2 * s)
    assert np.allclose(form.jacobian(w) @ v, difference, rtol=1e-5, atol=1e-5 * np.abs(difference).max())
