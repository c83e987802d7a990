"""The Lagrangian frame (solver/flow/lagrangian.py) on the periodic Taylor–Green vortex, and its walls.

Exact solution on the unit periodic square, b = -8π²/Re, compared at the particles' positions:
    u = -e^{bt} cos 2πx sin 2πy,  v = e^{bt} sin 2πx cos 2πy,
    p = -¼ e^{2bt} (cos 4πx + cos 4πy).
"""

import math

import numpy as np
import pytest

from solver.box import Box
from solver.flow import TIME_SCHEMES, integrate
from solver.flow.lagrangian import LagrangianFrame
from solver.flow.shifting import PAIRING_WEIGHT, concentration_gradient
from solver.particles import make_particles

RE = 100.0
H_PER_DX = 1.6


def vortex(points: np.ndarray, time: float) -> tuple[np.ndarray, np.ndarray]:
    x, y = points[:, 0], points[:, 1]
    amplitude = math.exp(-8 * math.pi**2 / RE * time)
    velocity = np.stack([-np.cos(2 * np.pi * x) * np.sin(2 * np.pi * y), np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y)], axis=1)
    return amplitude * velocity, -0.25 * amplitude**2 * (np.cos(4 * np.pi * x) + np.cos(4 * np.pi * y))


def trajectories(points: np.ndarray, t_end: float, steps: int = 50) -> np.ndarray:
    """Exact particle paths: RK4 on the exact velocity field."""
    x, dt = points.copy(), t_end / steps
    for k in range(steps):
        t = k * dt
        k1 = vortex(x, t)[0]
        k2 = vortex(x + 0.5 * dt * k1, t + 0.5 * dt)[0]
        k3 = vortex(x + 0.5 * dt * k2, t + 0.5 * dt)[0]
        k4 = vortex(x + dt * k3, t + dt)[0]
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def setup(nx: int, noise: float = 0.0, shifting: bool = True):
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("perturbed", box, nx, noise=noise) if noise else make_particles("cartesian", box, nx)
    h = H_PER_DX * particles.spacing
    frame = LagrangianFrame(box, particles.volume, h, "wendland_c2", RE, "corrected", shifting=shifting)
    velocity, pressure = vortex(particles.points, 0.0)
    return frame, frame.start(particles.points, velocity, pressure), h, box


def periodic_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return np.sqrt(((d - np.round(d)) ** 2).sum(axis=1))


def test_one_step_against_the_exact_solution_at_the_moved_particles() -> None:
    frame, state, h, _ = setup(32)
    dt = 0.25 * h
    new, info = frame.step("implicit2", state, dt)
    assert new.time == pytest.approx(dt) and info.poisson_iterations > 0
    # the particles went where the exact flow takes them (first step: forward Euler, O(dt²))
    exact_positions = trajectories(state.positions, dt)
    assert periodic_distance(new.positions, exact_positions).max() < 0.01 / 32
    exact_velocity, exact_pressure = vortex(new.positions, dt)
    error = np.linalg.norm(new.velocity - exact_velocity) / np.linalg.norm(exact_velocity)
    # measured 1.0e-3 (h = 1.6 dx); the same fields compared at the old positions are far off
    assert error < 2e-3
    stale = np.linalg.norm(new.velocity - vortex(state.positions, dt)[0]) / np.linalg.norm(exact_velocity)
    assert stale > 10 * error
    pressure_error = np.linalg.norm((new.pressure - new.pressure.mean()) - exact_pressure) / np.linalg.norm(exact_pressure)
    assert pressure_error < 0.1


@pytest.mark.parametrize("scheme", TIME_SCHEMES.names())
def test_every_scheme_follows_the_vortex_and_reuses_its_hierarchy(scheme: str) -> None:
    frame, state, h, _ = setup(24)
    dt = 0.25 * h if scheme != "explicit" else min(0.25 * h, 0.1 * h * h * RE)
    state, statistics = integrate(None, scheme, state, dt, 0.1, frame=frame)
    assert statistics.status == "ok" and state.time == pytest.approx(0.1)
    exact, _ = vortex(state.positions, state.time)
    # measured 2.4 % (explicit: non-incremental, viscous term explicit), 1.7 % and 0.3 %
    bound = {"explicit": 0.03, "implicit1": 0.02, "implicit2": 0.005}[scheme]
    assert np.linalg.norm(state.velocity - exact) / np.linalg.norm(exact) < bound
    # one model per step, but the AMG hierarchy is rebuilt only when it stops converging fast
    assert frame.n_models == statistics.n_steps + 1
    assert frame.pressure_solver.n_builds < statistics.n_steps


def test_shifting_evens_out_a_disordered_start_and_taylor_corrects_the_fields() -> None:
    frame, state, h, box = setup(24, noise=0.3)
    configuration = frame.configuration(state.positions)
    model = configuration.model
    before = np.abs(configuration.concentration_gradient()).mean()
    shift = frame.shift(configuration, state.velocity, 0.25 * h)
    assert 0 < np.sqrt((shift**2).sum(axis=1)).max() <= 0.2 / 24 + 1e-15
    after = np.abs(frame.configuration(box.wrap(state.positions + shift)).concentration_gradient()).mean()
    assert after < 0.8 * before
    # the Taylor correction f + δx·∇f is second order in δx: far closer than f itself
    target, _ = vortex(state.positions + shift, 0.0)
    corrected = state.velocity + np.einsum("id,imd->im", shift, model.gradient_tensor(state.velocity))
    # measured 0.11 on shifts of up to 0.2 dx
    assert np.abs(corrected - target).max() < 0.2 * np.abs(state.velocity - target).max()


def test_a_fluid_at_rest_stays_at_rest_on_the_lattice() -> None:
    frame, state, h, _ = setup(16)
    state.velocity[:] = 0.0
    state.pressure[:] = 0.0
    start = state.positions.copy()
    new, _ = frame.step("implicit2", frame.start(start, state.velocity, state.pressure), 0.25 * h)
    assert np.abs(new.velocity).max() < 1e-12 and periodic_distance(new.positions, start).max() < 1e-12


def test_without_walls_the_frame_shifts_with_the_plain_gradient_and_refuses_bad_settings() -> None:
    """The anti-pairing term acts within a support of a surface only: a periodic box has none, and its shift is unchanged."""
    _, state, h, box = setup(16, noise=0.3)
    frame = LagrangianFrame(box, setup(16, noise=0.3)[0].volume, h, "wendland_c2", RE, "corrected", pairing=PAIRING_WEIGHT)
    configuration = frame.configuration(state.positions)
    np.testing.assert_array_equal(configuration.concentration_gradient(), concentration_gradient(configuration.stencil, configuration.fluid))
    with pytest.raises(ValueError, match="pairing must be a finite number >= 0"):
        LagrangianFrame(box, frame.volume, h, "wendland_c2", RE, "corrected", pairing=-0.1)
    with pytest.raises(ValueError, match="cleanup_iterations must be an integer >= 0"):
        LagrangianFrame(box, frame.volume, h, "wendland_c2", RE, "corrected", cleanup_iterations=-1)
