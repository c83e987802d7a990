"""Mass balance and time accuracy of the transport θ-schemes (solver.transport).

The discrete mass Σ V_i c_i changes only by the boundary fluxes: the fluid–fluid pair fluxes
are antisymmetric, zero-flux walls exchange their ghost flux between fluid particles, and the
step's flux-form update makes the balance independent of the linear solver's tolerance
(:mod:`solver.transport.schemes`). Finite-volume style conservation as in LeVeque (2002), §2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.transport import FIXED, REACTIVE, TRANSPORT_SCHEMES, ZERO_FLUX, MassLedger, TransportModel, box_boundaries, step

SCHEMES = TRANSPORT_SCHEMES.names()


def box_model(n: int = 12, peclet: float = 10.0, flow: bool = True, faces: dict | None = None, rtol: float = 1e-10) -> tuple[TransportModel, np.ndarray]:
    """[0, 2] x [0, 1]: reservoir c = 1 at x = 0, reactive x = 2 (Da 1) and y = 1 (Da 10), zero flux at y = 0.

    The flow is the cell ψ = sin(πx/2) sin(πy), tangential on every side.
    """
    kernel = KERNELS["wendland_c2"]
    dx = 1.0 / n
    lattice = walled_lattice((2 * n, n), dx, (True, True), wall_layers(kernel.support * 1.3))
    faces = faces or {(0, -1): FIXED, (0, 1): REACTIVE, (1, -1): ZERO_FLUX, (1, 1): REACTIVE}
    damkohler = np.where(lattice.points[:, 1] > 1.0, 10.0, 1.0)
    boundaries = box_boundaries(lattice.points, np.zeros(2), np.array([2.0, 1.0]), faces, mirror=lattice.mirror, value=1.0, damkohler=damkohler)
    stencil = Stencil.build(lattice.points, np.full(lattice.points.shape[0], dx * dx), lattice.box, 1.3 * dx, kernel)
    x, y = lattice.points[boundaries.fluid].T
    velocity = np.column_stack([math.pi * np.sin(math.pi * x / 2) * np.cos(math.pi * y), -0.5 * math.pi * np.cos(math.pi * x / 2) * np.sin(math.pi * y)])
    model = TransportModel(stencil, boundaries, peclet, velocity if flow else None, rtol=rtol)
    return model, np.exp(-4.0 * ((x - 1.0) ** 2 + (y - 0.5) ** 2))


def run(model: TransportModel, c: np.ndarray, scheme: str, dt: float, n_steps: int) -> tuple[np.ndarray, MassLedger]:
    ledger = MassLedger.start(model, c)
    for _ in range(n_steps):
        c, info = step(model, c, dt, scheme)
        ledger.record(info.fluxes)
    return c, ledger


@pytest.mark.parametrize("scheme", SCHEMES)
def test_the_mass_balance_closes_with_a_reservoir_reactive_and_insulating_walls_and_flow(scheme: str) -> None:
    model, c = box_model()
    c, ledger = run(model, c, scheme, 0.02, 50)
    mass = model.mass(c)
    assert ledger.inflow > 0.05 and ledger.consumption > 0.05  # both boundaries matter
    assert abs(mass - ledger.initial) > 0.05 * ledger.initial
    assert abs(ledger.error(mass)) <= 1e-10


@pytest.mark.parametrize("scheme", SCHEMES)
def test_the_balance_does_not_depend_on_the_solver_tolerance(scheme: str) -> None:
    """A loose solve changes c by about its tolerance, not the balance (the flux-form update)."""
    loose, c0 = box_model(rtol=1e-4)
    tight, _ = box_model(rtol=1e-12)
    c_loose, ledger = run(loose, c0, scheme, 0.05, 10)
    c_tight, _ = run(tight, c0, scheme, 0.05, 10)
    assert abs(ledger.error(loose.mass(c_loose))) <= 1e-12
    assert 1e-9 < np.abs(c_loose - c_tight).max() < 1e-2


@pytest.mark.parametrize("scheme", SCHEMES)
def test_insulated_walls_with_flow_keep_the_mass_to_round_off(scheme: str) -> None:
    faces = {(0, -1): ZERO_FLUX, (0, 1): ZERO_FLUX, (1, -1): ZERO_FLUX, (1, 1): ZERO_FLUX}
    model, c = box_model(faces=faces)
    c_end, ledger = run(model, c, scheme, 0.05, 40)
    assert ledger.inflow == 0.0 and ledger.consumption == 0.0
    assert abs(model.mass(c_end) - ledger.initial) <= 1e-13 * ledger.initial
    assert np.abs(c_end - c).max() > 0.05  # the flow and diffusion did move it


@pytest.mark.parametrize("scheme", SCHEMES)
def test_each_scheme_reaches_its_order_in_time(scheme: str) -> None:
    """Errors against a 16-times finer Crank–Nicolson run of the same space discretisation."""
    model, c0 = box_model(n=8)
    t_end = 0.4
    reference, _ = run(model, c0, "crank_nicolson", t_end / 640, 640)
    errors = []
    for n_steps in (20, 40):
        c, _ = run(model, c0, scheme, t_end / n_steps, n_steps)
        errors.append(np.linalg.norm(c - reference))
    order = math.log2(errors[0] / errors[1])
    assert order > TRANSPORT_SCHEMES[scheme].order - 0.2, errors


def test_central_advection_adds_no_numerical_diffusion() -> None:
    """A pulse carried across a periodic box at Pe = 1e9: its variance stays put.

    An upwind flux would spread it at D_num ≈ |u| dx / 2 = 0.03 at 16 particles a unit length,
    about the physical D = 1/30 of ``slit_dispersion`` at Pe 30; the bound here is 1e-3 of that
    (measured: 1e-9, and Σc² changed by 8e-9 over the 100 steps).
    """
    n = 16
    kernel = KERNELS["wendland_c2"]
    lattice = walled_lattice((8 * n, n), 1.0 / n, (False, False), 1)
    boundaries = box_boundaries(lattice.points, np.zeros(2), np.array([8.0, 1.0]), {})
    stencil = Stencil.build(lattice.points, np.full(lattice.points.shape[0], 1.0 / n**2), lattice.box, 1.3 / n, kernel)
    x = lattice.points[:, 0]
    velocity = np.column_stack([np.ones_like(x), np.zeros_like(x)])
    model = TransportModel(stencil, boundaries, 1e9, velocity)
    c = np.exp(-((x - 4.0) ** 2) / (2 * 0.5**2))

    def spread(c: np.ndarray, centre: float) -> float:
        offset = np.mod(x - centre + 4.0, 8.0) - 4.0  # minimum image about the pulse's centre
        return float(np.dot(c, offset**2) / c.sum())

    start, t_end, dt = spread(c, 4.0), 2.0, 0.02
    for _ in range(round(t_end / dt)):
        c, _ = step(model, c, dt, "crank_nicolson")
    offset = np.mod(x - 2.0, 8.0) - 4.0  # the pulse should be at x = 6
    centre = 6.0 + float(np.dot(c, offset) / c.sum())
    numerical_diffusion = abs(spread(c, centre) - start) / (2 * t_end)
    assert numerical_diffusion < 1e-3 / 30.0
    assert abs(centre - 6.0) < 1e-2
