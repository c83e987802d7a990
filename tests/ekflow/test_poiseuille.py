"""The poiseuille scene against Morris et al.'s series (see ekflow/scenes/poiseuille.py).

u(y, t) = (g/2ν) y(1 - y) - Σ_{k odd} 4g/(ν π³ k³) sin(kπy) e^{-k²π²νt}, g = 8/Re, ν = 1/Re.
"""

import numpy as np
import pytest

from ekflow.scenes import run_scene
from ekflow.scenes.poiseuille import series_solution


def test_series_starts_at_rest_and_ends_parabolic() -> None:
    y = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(series_solution(y, 0.0, 0.025), 0.0, atol=1e-5)
    np.testing.assert_allclose(series_solution(y, 10.0, 0.025), 4 * y * (1 - y), atol=1e-12)


@pytest.mark.parametrize("scheme", ["implicit1", "implicit2"])
def test_morris_case_within_one_percent(scheme: str) -> None:
    """Re = 0.025: ≤ 1 % at 0.02, 0.1 and 0.5 viscous times and at the steady state."""
    dataset, result = run_scene("poiseuille", {"nx": 20, "Re": 0.025, "scheme": scheme})
    assert result.status == "ok"
    assert list(np.round(dataset["t"].values / 0.025, 6)) == [0.02, 0.1, 0.5, 2.0]
    assert np.all(dataset["u_l2_error"].values <= 0.01)
    assert float(dataset["max_v"]) < 1e-9
    assert set(np.unique(dataset["kind"].values)) == {0, 1}


def test_steady_profile_converges_at_second_order() -> None:
    errors = [float(run_scene("poiseuille", {"nx": nx})[0]["u_l2_error_final"]) for nx in (16, 32)]
    order = np.log2(errors[0] / errors[1])
    assert order >= 1.8, f"errors {errors}"


def test_lagrangian_frame_slides_the_fluid_past_fixed_walls_within_one_percent() -> None:
    """Lagrangian frame, Morris case (Re = 0.025, nx = 20), against the same series:

    u(y, t) = (g/2ν) y(1 - y) - Σ_{k odd} 4g/(ν π³ k³) sin(kπy) e^{-k²π²νt}, g = 8/Re, ν = 1/Re,

    evaluated at the fluid particles' current heights.
    """
    eulerian, _ = run_scene("poiseuille", {"nx": 20})
    dataset, result = run_scene("poiseuille", {"nx": 20, "frame": "lagrangian"})
    assert result.status == "ok"
    assert list(np.round(dataset["t"].values / 0.025, 6)) == [0.02, 0.1, 0.5, 2.0]
    errors = dataset["u_l2_error"].values
    # measured 0.698, 0.303, 0.336, 0.342 %: the Eulerian errors to 4 digits
    assert np.all(errors <= 0.01)
    np.testing.assert_allclose(errors, eulerian["u_l2_error"].values, rtol=1e-3)
    wall = dataset["kind"].values == 1
    fluid = ~wall
    # the wall particles did not move; the fluid slid along x (centreline speed 1 over t = 0.05,
    # one spacing, so the x positions are off the lattice) and kept its heights (measured 5e-6)
    np.testing.assert_array_equal(dataset["x"].values[wall], eulerian["x"].values[wall])
    np.testing.assert_array_equal(dataset["y"].values[wall], eulerian["y"].values[wall])
    length = np.unique(dataset["x"].values[wall]).size / 20  # the periodic strip along x
    slid = dataset["x"].values[fluid] - eulerian["x"].values[fluid]
    slid -= length * np.round(slid / length)
    assert 0.5 / 20 < np.abs(slid).max() <= 0.05 + 1e-12
    assert float(dataset["max_y_displacement"]) < 1e-3 / 20
    assert float(dataset["min_wall_distance"]) > 0.49 / 20
    # the sliding rows are not mirror-symmetric: a small spurious v (measured 1.3e-5)
    assert float(dataset["max_v"]) < 1e-4
