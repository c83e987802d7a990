"""The taylor_green scene against its exact solution (see ekflow/scenes/taylor_green.py).

u = -e^{bt} cos 2πx sin 2πy, v = e^{bt} sin 2πx cos 2πy, b = -8π²/Re on the unit periodic square.
"""

import numpy as np
import pytest

from ekflow.scenes import SCENES, run_scene


def test_reference_case_nx50_re100_implicit2_corrected() -> None:
    """The issue's benchmark case: speed L1 error ≤ 3e-3 and decay-rate error ≤ 0.5 % at t = 2."""
    dataset, result = run_scene("taylor_green", {"nx": 50, "Re": 100, "t_end": 2.0, "scheme": "implicit2", "operators": "corrected"})
    assert result.status == "ok"
    assert float(dataset["t_final"]) == pytest.approx(2.0)
    assert float(dataset["speed_l1_error"]) <= 3e-3
    assert float(dataset["decay_rate_error"]) <= 5e-3
    assert dataset.attrs["scene"] == "taylor_green"
    assert set(dataset["kind"].values) == {0}


def test_extruded_3d_vortex_matches_the_2d_one() -> None:
    common = {"nx": 16, "Re": 10, "t_end": 0.05, "dt": 0.0025}
    two, _ = run_scene("taylor_green", {**common, "dim": 2})
    three, _ = run_scene("taylor_green", {**common, "dim": 3})
    assert "w" in three and "z" in three
    assert abs(float(three["w"].max())) < 1e-10
    assert float(three["velocity_l2_error"]) == pytest.approx(float(two["velocity_l2_error"]), rel=0.05)


def test_extruded_3d_vortex_moves_as_the_2d_one_in_the_lagrangian_frame() -> None:
    """w stays zero up to the solver's tolerance; its Helmholtz solve is zero up to rounding and must not end the run.

    Measured at nx 12, t 0.2: speed error 0.0430 (3D) against 0.0424 (2D), velocity L2 error
    0.0926 against 0.0875, largest |w| 7e-10.
    """
    common = {"nx": 12, "Re": 100, "t_end": 0.2, "frame": "lagrangian"}
    two, _ = run_scene("taylor_green", {**common, "dim": 2})
    three, result = run_scene("taylor_green", {**common, "dim": 3})
    assert result.status == "ok", result.reason
    assert float(abs(three["w"]).max()) < 1e-8
    assert float(three["speed_l1_error"]) == pytest.approx(float(two["speed_l1_error"]), rel=0.05)


def test_explicit_scheme_diverges_at_a_hundred_times_its_limit() -> None:
    # h = 0.75 / 20; the explicit viscous limit is 0.1 h² Re
    dt = 100 * 0.1 * (0.75 / 20) ** 2 * 0.01
    dataset, result = run_scene("taylor_green", {"nx": 20, "Re": 0.01, "scheme": "explicit", "dt": dt, "t_end": 20 * dt})
    assert result.status == "diverged"
    assert dataset.attrs["status"] == "diverged" and int(dataset.attrs["failed_step"]) >= 1
    assert "speed_l1_error" not in dataset


LAGRANGIAN = {"frame": "lagrangian", "Re": 100, "scheme": "implicit2", "operators": "corrected"}
# measured (the defaults, h = 1.5 dx, dt = 0.15 h): 0.0045/0.0082/0.0162 at nx 32/24/16 and
# t = 0.25 (slope 1.85); 0.0032 at nx 32, t = 0.5; 0.0034 from the noise 0.3 start at nx 32, t = 0.5
LAGRANGIAN_L1_BOUND, LAGRANGIAN_ORDER_BOUND, LAGRANGIAN_NOISY_BOUND = 0.008, 1.8, 0.01


def test_eulerian_default_smoothing_length_is_unchanged() -> None:
    scene_parameters = SCENES["taylor_green"].resolve({})
    assert scene_parameters["frame"] == "eulerian" and scene_parameters["h_per_dx"] == 0.75
    assert SCENES["taylor_green"].resolve({"frame": "lagrangian"})["h_per_dx"] == 1.5


def test_lagrangian_vortex_at_re100() -> None:
    """Moving particles with shifting, nx = 32, t = 0.5: exact solution at the final positions."""
    dataset, result = run_scene("taylor_green", {**LAGRANGIAN, "nx": 32, "t_end": 0.5})
    assert result.status == "ok"
    assert float(dataset["speed_l1_error"]) <= LAGRANGIAN_L1_BOUND


def test_lagrangian_frame_converges_in_space() -> None:
    """Speed L1 error at t = 0.25 for nx = 16, 24, 32 (dt = 0.15 h, so dt shrinks with h).

    Exact: u = -e^{bt} cos 2πx sin 2πy, v = e^{bt} sin 2πx cos 2πy, b = -8π²/Re, at the
    particles' positions. The slope of log error against log h is the observed order.
    """
    sizes = (16, 24, 32)
    errors = [float(run_scene("taylor_green", {**LAGRANGIAN, "nx": nx, "t_end": 0.25})[0]["speed_l1_error"]) for nx in sizes]
    slope = np.polyfit(np.log(1.0 / np.asarray(sizes)), np.log(errors), 1)[0]
    assert slope >= LAGRANGIAN_ORDER_BOUND


def test_disordered_start_with_shifting_stays_bounded() -> None:
    dataset, result = run_scene("taylor_green", {**LAGRANGIAN, "nx": 32, "t_end": 0.5, "noise": 0.3})
    assert result.status == "ok"
    assert float(dataset["speed_l1_error"]) <= LAGRANGIAN_NOISY_BOUND


def test_disordered_start_without_shifting_ends_as_diverged_with_the_reason() -> None:
    """Without shifting the 0.3 dx start degenerates until the projection no longer removes the
    divergence (max |div u| h / max |u| measured 0.4 to 0.9; 0.13 at most with shifting): a
    failed run, recorded with its step and reason, not an `ok` with a meaningless field."""
    dataset, result = run_scene("taylor_green", {**LAGRANGIAN, "nx": 32, "t_end": 0.5, "noise": 0.3, "shifting": False})
    assert result.status == "diverged"
    assert result.reason.startswith("particle disorder: max |div u| h / max |u|")
    assert result.failed_step is not None and 1 <= result.failed_step <= int(0.5 / float(dataset["dt"])) + 1
