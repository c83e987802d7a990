"""The gouy_chapman scene (ekflow/scenes/gouy_chapman.py).

Exact solution, semi-infinite electrolyte: ψ = 4 artanh(tanh(ζ/4) e^{-κx}). The scene measures
against the exact solution of what it simulates, the half slit ψ(0) = ζ, ψ'(1) = 0 (first
integral ψ'² = 2κ²(cosh ψ - cosh ψ(1))), which differs from the formula by ≤ 2e-4 at κ = 10.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ekflow.cli import main
from ekflow.scenes import run_scene


@pytest.mark.parametrize(("zeta", "nx"), [(1.0, 200), (4.0, 200), (10.0, 400), (40.0, 1600), (-40.0, 1600)])
def test_error_within_a_thousandth_of_zeta(zeta: float, nx: int) -> None:
    """max over κx ≥ 0.3 of |ψ - ψ_ref| ≤ 1e-3 |ζ| at κ = 10 (the scene solves in w = tanh(ψ/4), second order at any ζ)."""
    dataset, result = run_scene("gouy_chapman", {"zeta": zeta, "kappa": 10.0, "nx": nx})
    assert result.status == "ok", result.reason
    assert float(dataset["psi_max_error_relative"]) <= 1e-3
    assert int(dataset["newton_iterations"]) <= 30
    assert float(dataset["reference_semi_infinite_difference"]) <= 2e-4
    psi = dataset["psi"].values
    assert np.all(np.isfinite(psi)) and np.all(np.abs(psi) <= abs(zeta))
    charge = dataset["charge"].values[dataset["kind"].values == 0]
    assert np.all(np.sign(charge) == -np.sign(zeta))  # counter-charge


def test_second_order_at_zeta_4() -> None:
    nxs = np.array([50, 100, 200])
    errors = [float(run_scene("gouy_chapman", {"zeta": 4.0, "nx": int(nx)})[0]["psi_max_error"]) for nx in nxs]
    slope = np.polyfit(np.log(1.0 / nxs), np.log(errors), 1)[0]  # log error against log h
    assert slope >= 1.8, errors


def test_kappa_100_and_negative_zeta_without_warnings() -> None:
    """RuntimeWarnings are errors (pyproject): sinh/cosh of ψ up to 40 at κ = 100."""
    dataset, result = run_scene("gouy_chapman", {"zeta": -40.0, "kappa": 100.0, "nx": 400})
    assert result.status == "ok" and int(dataset["newton_iterations"]) <= 30


@pytest.mark.parametrize("model", ["debye_huckel", "bikerman"])
def test_other_models_against_their_own_solution(model: str) -> None:
    """Debye–Hückel: ζ cosh(κ(1 - x))/cosh κ; Bikerman (ν = 0.3): its own first integral."""
    dataset, result = run_scene("gouy_chapman", {"zeta": 4.0, "nx": 200, "pb_model": model, "nu": 0.3})
    assert result.status == "ok"
    assert float(dataset["psi_max_error_relative"]) <= 1e-3


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("kappa=0", "parameter 'kappa' = 0 is out of range"),
        ("kappa=-1", "parameter 'kappa' = -1 is out of range"),
        ("kappa=nan", "parameter 'kappa' = 'nan' is not finite"),
        ("zeta=inf", "parameter 'zeta' = 'inf' is not finite"),
        ("zeta=41", "parameter 'zeta' = 41 is out of range"),
        ("pb_model=poisson", "parameter 'pb_model' = 'poisson' is not allowed"),
        ("nu=2", "parameter 'nu' = 2 is out of range"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys, setting: str, message: str) -> None:
    out = tmp_path / "never" / "run.nc"
    assert main(["scene", "gouy_chapman", "--set", setting, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("ekflow: error: ") and message in captured.err
    assert captured.out == "" and not out.parent.exists()
