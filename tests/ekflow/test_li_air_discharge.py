"""The li_air_discharge scene: oxygen balance, clogging, and the reaction- against transport-limited regimes.

References: the oxygen balance dissolved + reacted + trapped = initial + ∫ inflow holds to
round-off by construction (antisymmetric pair fluxes, flux-form steps, exact accounting of
converted particles), so it is checked to 1e-10 at every output time. The regimes follow the
Thiele modulus φ² = Da Pe S_v L² (S_v ≈ 6 here): Da = 0.01 (φ² ≈ 0.06) is reaction-limited and
fills the cathode uniformly; Da = 100 (φ² ≈ 600) is transport-limited and fills the air side
first (Jithin, Das & De 2016; Gao et al. 2023), so its capacity is lower and it clogs sooner.
"""

import numpy as np
import pytest

from ekflow.scenes import run_scene

SMALL = {"size": 32, "grain_radius": 0.1, "zeta": 0.0}


def _deposit_by_depth(dataset) -> tuple[float, float]:
    """Deposit share of the particles in the air-side and the separator-side quarter of the cathode."""
    x, label = dataset["x"].values, dataset["label"].values
    air, separator = (x > 0) & (x < 0.25), (x > 0.75) & (x < 1.0)
    return float((label[air] == 2).mean()), float((label[separator] == 2).mean())


def test_a_discharge_clogs_with_its_oxygen_balanced() -> None:
    dataset, result = run_scene("li_air_discharge", {**SMALL, "Da": 1.0})
    assert result.status == "clogged" and "t = " in result.reason
    d, series = result.diagnostics, result.series
    assert d["oxygen_balance_error"] <= 1e-10
    assert np.all(np.abs(series["balance_error"]) <= 1e-10)
    assert d["n_conversions"] > 0 and d["n_rebuilds"] > 1
    assert np.all(np.diff(series["porosity"]) <= 0) and series["porosity"][-1] < series["porosity"][0]
    assert np.all(np.diff(series["deposit_volume"]) > 0)
    assert np.all(series["current"] > 0)
    assert series["permeability"][-1] < series["permeability"][0]
    # every O₂ consumed is Li₂O₂ of volume Ω
    assert series["deposit_volume"][-1] == pytest.approx(0.02 * d["capacity"], rel=1e-12)
    assert d["clogging_time"] == d["t_final"] < 400.0
    assert dataset["snapshot_label"].dims == ("snapshot", "particle")
    assert dataset.sizes["snapshot"] == dataset.sizes["t"]


def test_reaction_limited_discharge_fills_uniformly_and_holds_more() -> None:
    runs = {}
    for da, dt in ((0.01, 10.0), (1.0, 1.0), (100.0, 0.2)):
        dataset, result = run_scene("li_air_discharge", {**SMALL, "Da": da, "dt": dt, "t_end": 4000.0, "output_every": 400.0})
        assert result.status == "clogged"
        assert result.diagnostics["oxygen_balance_error"] <= 1e-10
        runs[da] = (result.diagnostics, _deposit_by_depth(dataset))
    times = [runs[da][0]["clogging_time"] for da in (0.01, 1.0, 100.0)]
    assert times[0] > times[1] > times[2]
    assert runs[0.01][0]["capacity"] > 1.5 * runs[100.0][0]["capacity"]
    air, separator = runs[100.0][1]
    assert air > 0.1 and separator == 0.0  # transport-limited: the air side fills, the back stays clean
    air, separator = runs[0.01][1]
    assert separator > 0.5 * air  # reaction-limited: the back fills as the front does


def test_transported_ions_and_the_field_driven_recirculation() -> None:
    """ion_model pnp with a strong Li⁺ uptake depletes the cation; E drives an electro-osmotic recirculation."""
    # (with ion_sink 50 the Li⁺ minimum falls to about 0.005 of the bulk; 2 gives about 0.26)
    _, result = run_scene("li_air_discharge", {"size": 24, "grain_radius": 0.12, "zeta": -2.0, "ion_model": "pnp", "ion_sink": 50.0, "E": 0.5, "t_end": 6.0, "output_every": 2.0})
    assert result.status in ("ok", "clogged")
    assert result.diagnostics["oxygen_balance_error"] <= 1e-10
    assert np.all(result.series["eo_speed"] > 0)
    assert result.diagnostics["min_cation"] < 1.0
