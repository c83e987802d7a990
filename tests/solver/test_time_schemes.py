"""Time schemes on the periodic Taylor–Green vortex (fixed particles on the lattice).

Exact solution on the unit periodic square, b = -8π²/Re:
    u = -e^{bt} cos 2πx sin 2πy,  v = e^{bt} sin 2πx cos 2πy,
    p = -¼ e^{2bt} (cos 4πx + cos 4πy).
"""

import math

import numpy as np
import pytest

from solver.box import Box
from solver.flow import TIME_SCHEMES, FlowModel, FlowState, integrate, stable_time_step
from solver.operators import Stencil
from solver.particles import make_particles

H_PER_DX = 0.75


def vortex(points: np.ndarray, time: float, reynolds: float) -> tuple[np.ndarray, np.ndarray]:
    x, y = points[:, 0], points[:, 1]
    amplitude = math.exp(-8 * math.pi**2 / reynolds * time)
    velocity = np.stack(
        [-np.cos(2 * np.pi * x) * np.sin(2 * np.pi * y), np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y)], axis=1
    )
    pressure = -0.25 * (np.cos(4 * np.pi * x) + np.cos(4 * np.pi * y))
    return amplitude * velocity, amplitude**2 * pressure


def setup(nx: int, reynolds: float, operators: str = "corrected"):
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, nx)
    h = H_PER_DX * particles.spacing
    stencil = Stencil.build(particles.points, particles.volume, box, h, "wendland_c2")
    return FlowModel(stencil, reynolds, operators), particles.points, h


def run(nx: int, reynolds: float, scheme: str, dt: float, t_end: float, operators: str = "corrected"):
    model, points, _ = setup(nx, reynolds, operators)
    velocity, pressure = vortex(points, 0.0, reynolds)
    state, statistics = integrate(model, scheme, FlowState(velocity, pressure), dt, t_end)
    return state, statistics, points


@pytest.mark.parametrize("scheme", TIME_SCHEMES.names())
def test_every_scheme_follows_the_decaying_vortex(scheme: str) -> None:
    reynolds, t_end = 10.0, 0.05
    model, points, h = setup(24, reynolds)
    dt = stable_time_step(h, reynolds, 1.0, scheme)
    velocity, pressure = vortex(points, 0.0, reynolds)
    state, statistics = integrate(model, scheme, FlowState(velocity, pressure), dt, t_end)
    assert statistics.status == "ok"
    assert state.time == pytest.approx(t_end)
    exact, _ = vortex(points, t_end, reynolds)
    assert np.linalg.norm(state.velocity - exact) / np.linalg.norm(exact) < 0.02
    # an approximate projection (the discrete ∇·∇ is not the SPH Laplacian): small, not zero,
    # against velocity gradients of 2π max|u|
    scale = 2 * np.pi * np.abs(state.velocity).max()
    assert np.abs(model.divergence(state.velocity)).max() < 0.01 * scale


def velocity_error(state: FlowState, points: np.ndarray, reynolds: float) -> float:
    exact, _ = vortex(points, state.time, reynolds)
    return float(np.linalg.norm(state.velocity - exact) / np.linalg.norm(exact))


def test_spatial_order_of_implicit2_on_the_lattice() -> None:
    reynolds, t_end, dt = 10.0, 0.1, 0.001
    sizes = np.array([16, 32, 64])
    errors = [velocity_error(*run(nx, reynolds, "implicit2", dt, t_end)[::2], reynolds) for nx in sizes]
    slope = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    print(f"spatial errors {errors}, order {slope:.2f}")
    assert slope >= 1.8, f"errors {errors}, observed order {slope:.2f}"


@pytest.mark.parametrize(("scheme", "expected"), [("implicit1", 1.0), ("implicit2", 2.0)])
def test_temporal_order(scheme: str, expected: float) -> None:
    """Errors against a run with a 16 times smaller step on the same particles."""
    reynolds, t_end, nx = 10.0, 0.2, 20
    reference, _, _ = run(nx, reynolds, scheme, 0.2 / 320, t_end)
    steps = np.array([0.2 / 10, 0.2 / 20, 0.2 / 40])
    errors = [np.linalg.norm(run(nx, reynolds, scheme, dt, t_end)[0].velocity - reference.velocity) for dt in steps]
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    print(f"{scheme}: temporal errors {errors}, order {slope:.2f}")
    assert slope == pytest.approx(expected, abs=0.25), f"errors {errors}"


def test_low_reynolds_with_a_hundred_times_the_explicit_step() -> None:
    """Re = 0.01, dt = 100 × 0.1 h² Re: the implicit schemes stay bounded, explicit diverges."""
    reynolds, nx = 0.01, 20
    model, points, h = setup(nx, reynolds)
    dt = 100 * 0.1 * h * h * reynolds
    t_end = 20 * dt
    velocity, pressure = vortex(points, 0.0, reynolds)
    exact, _ = vortex(points, t_end, reynolds)
    for scheme in ("implicit1", "implicit2"):
        state, statistics = integrate(model, scheme, FlowState(velocity.copy(), pressure.copy()), dt, t_end)
        assert statistics.status == "ok"
        speeds = np.array(statistics.max_speed)
        assert speeds.max() <= 1.0 + 1e-12, "bounded by the initial speed"
        # accurate on the scale of the flow: the vortex has all but vanished, as it should
        assert np.abs(state.velocity - exact).max() < 1e-3
        if scheme == "implicit1":
            assert np.all(np.diff(speeds) < 0), "backward Euler decays monotonically"
    _, statistics = integrate(model, "explicit", FlowState(velocity.copy(), pressure.copy()), dt, t_end)
    assert statistics.status == "diverged"
    assert statistics.failed_step is not None and statistics.failed_step <= 20
    # an unforced vortex: its energy growth is caught before the speed runs away
    assert statistics.reason.startswith("energy growth")
