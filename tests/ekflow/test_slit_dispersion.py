"""The slit_dispersion scene against Taylor–Aris dispersion, D_eff = D (1 + Pe²/210).

Taylor (1953), Proc. R. Soc. A 219, 186; Aris (1956), Proc. R. Soc. A 235, 67; for plane
Poiseuille flow between plates a gap h apart the coefficient is 1/210. Measured with the
defaults (16 particles across, Crank–Nicolson): errors 1.0e-6 (Pe 0), 1.3e-3 (Pe 10), 3.2e-3
(Pe 30); mass balance errors 5e-14, 2e-14, 5e-14.
"""

from __future__ import annotations

import numpy as np
import pytest

from ekflow.scenes import SCENES, run_scene
from ekflow.scenes.slit_dispersion import taylor_aris


@pytest.mark.parametrize("peclet", [0.0, 10.0, 30.0])
def test_the_dispersion_matches_taylor_aris(peclet: float) -> None:
    dataset, result = run_scene("slit_dispersion", {"Pe": peclet})
    assert result.status == "ok", result.reason
    d = result.diagnostics
    diffusivity = 1.0 / peclet if peclet > 0 else 1.0
    assert d["dispersion_reference"] == pytest.approx(diffusivity * taylor_aris(peclet))
    assert d["dispersion_error"] < 0.03
    assert d["dispersion_error"] < 0.01  # measured 3e-3 at most: a regression guard
    assert d["mass_balance_error"] <= 1e-10
    assert d["t_final"] == pytest.approx(1.0 / diffusivity)
    assert float(dataset["dispersion_error"]) == d["dispersion_error"]
    variance = result.series["variance"]
    assert np.all(np.diff(variance) > 0)


def test_the_scene_is_registered_with_its_headline_error() -> None:
    scene = SCENES["slit_dispersion"]
    assert scene.error_diagnostic == "dispersion_error"
    assert scene.resolve({})["scheme"] == "crank_nicolson"


def test_measuring_before_the_end_is_required() -> None:
    _, result = run_scene("slit_dispersion", {"measure_from": 2.0, "diffusion_times": 1.0})
    assert result.status == "failed" and "measure_from" in result.reason
