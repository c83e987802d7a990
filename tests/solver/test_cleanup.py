"""The divergence clean-up (solver/flow/cleanup.py) against the exact smallest-energy correction.

The exact correction of a velocity u with D u ≠ 0 is δu = -V⁻¹Dᵀψ with (D V⁻¹ Dᵀ) ψ = D u
(the orthogonal projection onto D u = 0 in Σ V |u|²), here by a dense pseudo-inverse. The
clean-up's CG reaches it as its target goes to zero, never adds kinetic energy at any
iteration count, and leaves a velocity whose defect is below its target untouched.
"""

import numpy as np
import pytest

from solver.box import Box
from solver.flow.cleanup import CLEANUP_TARGET, remove_divergence
from solver.flow.model import FlowModel
from solver.operators import Stencil
from solver.particles import make_particles


def disordered(nx: int = 10, seed: int = 4):
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("perturbed", box, nx, noise=0.3, seed=seed)
    model = FlowModel(Stencil.build(particles.points, particles.volume, box, 1.6 / nx, "wendland_c2"), 1.0, "corrected")
    rng = np.random.default_rng(seed)
    return model, particles.volume, rng.normal(size=(particles.points.shape[0], 2))


def defect(model: FlowModel, velocity: np.ndarray) -> float:
    return float(np.abs(model.divergence(velocity)).max()) * model.h / float(np.sqrt((velocity**2).sum(axis=1)).max())


def test_the_clean_up_reaches_the_exact_smallest_energy_correction() -> None:
    model, volume, velocity = disordered()
    cleaned, info = remove_divergence(model, velocity, volume, target=1e-12, max_iterations=2000)
    divergence = model.divergence_matrix.toarray()
    inverse_volume = np.tile(1.0 / volume, 2)
    operator = divergence @ (inverse_volume[:, None] * divergence.T)
    psi = np.linalg.pinv(operator) @ (divergence @ velocity.T.ravel())
    exact = velocity - (inverse_volume * (divergence.T @ psi)).reshape(2, -1).T
    assert info.iterations > 0 and info.after <= 1e-12 < info.before
    np.testing.assert_allclose(cleaned, exact, atol=1e-9 * np.abs(velocity).max())


@pytest.mark.parametrize("iterations", [1, 3, 10, 30])
def test_no_number_of_iterations_adds_kinetic_energy(iterations: int) -> None:
    model, volume, velocity = disordered(seed=iterations)
    cleaned, info = remove_divergence(model, velocity, volume, target=0.0, max_iterations=iterations)
    assert info.iterations == iterations
    assert (volume * (cleaned**2).sum(axis=1)).sum() <= (volume * (velocity**2).sum(axis=1)).sum()
    assert info.after < info.before
    assert defect(model, cleaned) == pytest.approx(info.after, rel=1e-6)


def test_a_velocity_within_the_target_is_left_as_it_is() -> None:
    model, volume, velocity = disordered()
    cleaned, _ = remove_divergence(model, velocity, volume, target=0.0, max_iterations=2000)
    assert defect(model, cleaned) < CLEANUP_TARGET
    again, info = remove_divergence(model, cleaned, volume)
    assert info.iterations == 0
    np.testing.assert_array_equal(again, cleaned)


def test_rows_left_out_keep_their_divergence_out_of_the_target() -> None:
    model, volume, velocity = disordered()
    rows = np.ones(velocity.shape[0], dtype=bool)
    rows[:10] = False
    cleaned, info = remove_divergence(model, velocity, volume, rows, target=1e-10, max_iterations=2000)
    divergence = np.abs(model.divergence(cleaned)) * model.h / float(np.sqrt((velocity**2).sum(axis=1)).max())
    assert divergence[rows].max() <= 1e-9
    assert divergence[~rows].max() > 1e-3
