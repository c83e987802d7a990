"""The steady Stokes solve: Krylov on the fixed point of the implicit1 step (solver/flow/steady.py).

Reference: body-force-driven periodic shear flow, f = (sin 2πy, 0): the steady Stokes solution
is u = Re sin(2πy) / (4π²), p = 0 (exact; the corrected operators are second order on the
lattice), and the steady state of time-marching the same model (its fixed point).
"""

import math

import numpy as np
import pytest

from ekflow.scenes import run_scene
from solver.box import Box
from solver.flow import FlowModel, FlowState, integrate
from solver.flow import steady
from solver.flow.steady import momentum_residual, solve_steady
from solver.operators import Stencil
from solver.particles import make_particles


def shear_model(nx: int, reynolds: float = 1.0):
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, nx)
    stencil = Stencil.build(particles.points, particles.volume, box, 1.3 * particles.spacing, "wendland_c2")
    force = np.zeros((particles.n_particles, 2))
    force[:, 0] = np.sin(2 * np.pi * particles.points[:, 1])
    return FlowModel(stencil, reynolds, "corrected", lambda t: force), particles.points


def rest(model: FlowModel) -> FlowState:
    return FlowState(np.zeros((model.n_fluid, model.dim)), np.zeros(model.n_fluid))


def test_the_steady_solve_reaches_the_exact_shear_flow_at_second_order() -> None:
    errors = []
    for nx in (16, 32):
        model, points = shear_model(nx)
        state, statistics = solve_steady(model, rest(model), 10.0, 1e-8)
        assert statistics.status == "ok" and statistics.steady and statistics.n_steps < 20
        assert momentum_residual(model, state) <= 1e-8
        exact = np.sin(2 * np.pi * points[:, 1]) / (4 * math.pi**2)
        errors.append(np.abs(state.velocity[:, 0] - exact).max() / exact.max())
        assert np.abs(state.velocity[:, 1]).max() < 1e-10
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.2)


def test_the_answer_does_not_depend_on_the_step_of_the_map_and_equals_the_marched_steady_state() -> None:
    model, _ = shear_model(16)
    answers = [solve_steady(model, rest(model), dt, 1e-9)[0].velocity for dt in (1.0, 100.0)]
    assert np.abs(answers[0] - answers[1]).max() < 1e-9 * np.abs(answers[0]).max()
    marched, statistics = integrate(model, "implicit1", rest(model), 0.2, 40.0)
    assert np.abs(marched.velocity - answers[0]).max() < 1e-7 * np.abs(answers[0]).max()


def test_a_spent_step_budget_is_a_failed_run_with_the_residual() -> None:
    model, _ = shear_model(16)
    _, statistics = solve_steady(model, rest(model), 10.0, 1e-12, max_steps=3)
    assert statistics.status == "failed" and "after 3 steps" in statistics.reason and statistics.n_steps == 4  # the last evaluates the final iterate


def test_marching_past_cylinders_creeps_towards_the_steady_solve() -> None:
    """cylinder_lattice (walls, mirrors, a curved surface): the march's drag approaches the steady
    solve's slowly (nx 24, c 0.2, measured: 50.762, 50.735, 50.693 at t 10, 40, 160 against 50.682
    in 94 steps), so the test marches to t 10 and 40 only."""
    common = {"nx": 24, "solid_fraction": 0.2}
    _, steady = run_scene("cylinder_lattice", {**common, "method": "steady", "steady_rtol": 1e-6})
    assert steady.status == "ok" and steady.diagnostics["n_steps"] < 150
    target = steady.diagnostics["drag_K"]
    gaps = []
    for t_end in (10.0, 40.0):
        _, marched = run_scene("cylinder_lattice", {**common, "method": "march", "t_end": t_end, "steady_tol": 1e-12})
        gaps.append(marched.diagnostics["drag_K"] / target - 1.0)
    assert 0 < gaps[1] < 0.7 * gaps[0] < 2e-3


def test_a_stagnating_restart_grows_and_the_solve_keeps_its_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """cylinder_lattice nx 24, c 0.2 with a restart of 4: every cycle that keeps more than half its residual doubles it.

    Measured: 523 steps with the restart held at 4, 160 with it growing (94 with the default
    200), K 50.682 in all three to 1e-5.
    """
    case = {"nx": 24, "solid_fraction": 0.2, "method": "steady", "steady_rtol": 1e-6}
    monkeypatch.setattr(steady, "RESTART", 4)
    monkeypatch.setattr(steady, "STAGNATION", math.inf)
    _, held = run_scene("cylinder_lattice", case)
    monkeypatch.setattr(steady, "STAGNATION", 0.5)
    _, grown = run_scene("cylinder_lattice", case)
    assert held.status == "ok" and grown.status == "ok"
    assert grown.diagnostics["n_steps"] < 0.5 * held.diagnostics["n_steps"]
    assert grown.diagnostics["drag_K"] == pytest.approx(held.diagnostics["drag_K"], rel=1e-5)
