"""Honest statuses: energy growth and non-finite fields end a run ``diverged``.

References: an unforced incompressible flow's kinetic energy cannot grow (the energy
equality dE/dt = -ν‖∇u‖²); the Taylor–Green start on 0.3 dx disorder, the
``stability_taylor_green_disorder`` campaign (Re 0.01, nx 20, h 0.75 dx), decays by
e^{-8π² t/Re} = e^{-22} by t_end, so what is left is the uniform flow the sampled start
carries (mean speed 2.5e-3 of the initial one), which a periodic flow keeps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ekflow.scenes import run_scene
from ekflow.scenes.scene import SceneResult, honest_status

CAMPAIGN = {"Re": 0.01, "nx": 20, "h_per_dx": 0.75, "noise": 0.3, "t_end": 2.8125e-3, "frame": "eulerian"}
EXPLICIT_LIMIT = 1.40625e-6


@pytest.mark.parametrize("factor", [10, 100])
@pytest.mark.parametrize("scheme", ["implicit1", "implicit2"])
@pytest.mark.parametrize("operators", ["standard", "corrected"])
def test_implicit_runs_on_disorder_decay(operators, scheme, factor):
    dataset, result = run_scene("taylor_green", {**CAMPAIGN, "scheme": scheme, "operators": operators, "dt": factor * EXPLICIT_LIMIT})
    assert result.status == "ok", result.reason
    assert float(dataset["speed_l1_error_vs_initial"]) <= 1e-2


def test_explicit_run_beyond_its_limit_ends_diverged_with_energy_growth():
    _, result = run_scene("taylor_green", {**CAMPAIGN, "scheme": "explicit", "operators": "corrected", "dt": 10 * EXPLICIT_LIMIT})
    assert result.status == "diverged"
    assert result.reason.startswith("energy growth")


def test_non_finite_solved_field_is_diverged_but_a_nan_reference_is_not():
    fields = {"x": np.zeros(3), "u": np.array([0.0, math.nan, 1.0]), "psi_reference": np.array([math.nan, 0.0, 0.0])}
    result = honest_status(SceneResult(fields=fields, diagnostics={}, status="ok"))
    assert result.status == "diverged" and result.reason == "non-finite field 'u'"
    fields["u"] = np.zeros(3)
    assert honest_status(SceneResult(fields=fields, diagnostics={}, status="ok")).status == "ok"
    # a failed run keeps its own status and reason
    failed = SceneResult(fields={"u": np.array([math.inf])}, diagnostics={}, status="failed", reason="Newton")
    assert honest_status(failed).reason == "Newton"
