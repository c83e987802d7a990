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


@pytest.mark.parametrize("E", [0.0, 0.5])
def test_an_incremental_rebuild_gives_the_models_of_a_fresh_build(E: float) -> None:
    """After voxels convert, the kept stencil, relabelled phases, warm PB on the kept hierarchy and adopted
    transport solvers give what a build from scratch on the new image gives (flow solved at every change)."""
    from ekflow.scenes.li_air_discharge import Discharge
    from ekflow.scenes.random_electrode import electrode_image
    from ekflow.scenes.scene import SCENES
    from solver.transport import step

    parameters = SCENES["li_air_discharge"].resolve({"size": 24, "grain_radius": 0.12, "zeta": -2.0, "E": E, "flow_update": 0.0})
    labels = electrode_image(2, 24, parameters["porosity"], parameters["grain_radius"], parameters["seed"])
    run = Discharge(labels, parameters)
    run.rebuild()
    concentration = run.transport.steady()
    run.transport.step_solver(1.0, parameters["dt"])  # the step solver exists before the change, so it is adopted
    rng = np.random.default_rng(1)
    for _ in range(2):
        pore = np.argwhere(run.growth.labels == 0)
        for voxel in pore[rng.choice(len(pore), 3, replace=False)]:
            run.growth.labels[tuple(voxel)] = 2
        kept = run.geometry.fluid
        run.rebuild()
        concentration = concentration[np.cumsum(kept)[run.geometry.fluid] - 1]
    fresh = Discharge(run.growth.labels, parameters)
    fresh.rebuild()
    assert np.array_equal(run.geometry.fluid, fresh.geometry.fluid)
    assert np.array_equal(run.geometry.surface_distance, fresh.geometry.surface_distance)
    # the advective part follows the velocity, which two steady solves (to 1e-6) give alike to about that
    assert abs(run.transport.matrix - fresh.transport.matrix).max() <= (1e-5 if E else 1e-12) * abs(fresh.transport.matrix).max()
    assert np.abs(run.psi - fresh.psi).max() <= 1e-8 * np.abs(fresh.psi).max()
    if E:
        assert np.abs(run.velocity - fresh.velocity).max() <= 1e-4 * np.abs(fresh.velocity).max()
    else:
        assert not np.any(run.velocity)
    kept_step, _ = step(run.transport, concentration, parameters["dt"], "backward_euler")
    fresh_step, _ = step(fresh.transport, concentration, parameters["dt"], "backward_euler")
    assert np.abs(kept_step - fresh_step).max() <= 1e-8
    assert run.transport.step_solver(1.0, parameters["dt"]).n_builds <= 2


def test_the_flow_kept_until_a_percent_of_the_pores_converted_changes_the_discharge_little() -> None:
    """flow_update 0.01 against a steady Stokes solve after every conversion (the default), with a field on.

    Measured: capacity 5.637 against 5.676 (-0.7 %) with 10 flow solves instead of 32; without
    the field 5.609, so the lag takes about half the flow's own effect at this size.
    """
    base = {"size": 24, "grain_radius": 0.12, "zeta": -2.0, "E": 2.0, "Pe": 10.0, "t_end": 60.0, "output_every": 10.0}
    every, kept = (run_scene("li_air_discharge", {**base, "flow_update": share})[1] for share in (0.0, 0.01))
    assert kept.diagnostics["n_flow_solves"] < every.diagnostics["n_flow_solves"] / 3
    assert kept.diagnostics["capacity"] == pytest.approx(every.diagnostics["capacity"], rel=1e-2)
    assert np.allclose(kept.series["deposit_volume"], every.series["deposit_volume"], rtol=1e-2)
