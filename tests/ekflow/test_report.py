"""ekflow report: the Pareto front, the cheapest-run table, cost ratios and observed orders.

The synthetic campaign has error = C h² and wall time = k nx³ per operator family (C = 1, k =
1e-5 for corrected; C = 4, k = 0.5e-5 for standard), so every answer can be worked out by hand.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ekflow.campaigns.collect import campaign_dataset
from ekflow.campaigns.expand import expand_runs
from ekflow.campaigns.schema import validate_document
from ekflow.campaigns.yamlsafe import Document
from ekflow.reports import analysis, read_campaign
from ekflow.reports.orders import fit_order
from ekflow.reports.pareto import cheapest_per_level, cost_on_front, cost_ratio, pareto_front

FAMILY = {"corrected": (1.0, 1e-5), "standard": (4.0, 0.5e-5)}


def synthetic_campaign(folder: Path) -> Path:
    """A collected taylor_green campaign: nx x operators x scheme, explicit runs all diverged."""
    data = {
        "name": "synthetic",
        "scene": "taylor_green",
        "parameters": {"Re": 100.0},
        "sweep": {"grid": {"nx": [16, 32, 64], "operators": ["standard", "corrected"], "scheme": ["implicit2", "explicit"]}},
        "output": str(folder),
    }
    # an output outside the (notional) file's folder is given as the command line would: explicitly
    campaign = validate_document(Document(data=data, source="synthetic.yaml"), output=folder)
    runs = expand_runs(campaign)
    entries = {}
    for run in runs:
        nx, family, scheme = run.parameters["nx"], run.parameters["operators"], run.parameters["scheme"]
        constant, cost = FAMILY[family]
        if scheme == "explicit":
            entries[run.key] = {"status": "diverged", "reason": "runaway velocity: max |u| = 2e+03 > 1e+03",
                                "failed_step": 7, "diagnostics": {"wall_time": 0.001, "speed_l1_error": None}}
        else:
            entries[run.key] = {"status": "ok", "diagnostics": {"wall_time": cost * nx**3, "speed_l1_error": constant / nx**2}}
    dataset = campaign_dataset(campaign, runs, entries, {"Conventions": "CF-1.11"})
    folder.mkdir(parents=True, exist_ok=True)
    dataset.to_netcdf(folder / "campaign.nc")
    return folder


def test_pareto_front_by_hand() -> None:
    cost = [1.0, 2.0, 3.0, 4.0, 2.0, math.nan, 5.0]
    error = [0.5, 0.6, 0.1, 0.1, 0.2, 1e-9, 0.01]
    # 1 is beaten by 0; 3 ties 2's error at a higher cost; 5 has no cost
    assert pareto_front(cost, error).tolist() == [0, 4, 2, 6]


def test_cheapest_run_per_level_by_hand() -> None:
    cost = [1.0, 2.0, 3.0, 10.0]
    error = [0.5, 0.05, 0.004, 0.0009]
    assert cheapest_per_level(cost, error, (1.0, 1e-1, 1e-2, 1e-3, 1e-4)) == [0, 1, 2, 3, None]


def test_cost_on_front_is_a_power_law_between_front_runs() -> None:
    # cost 1 at error 1e-2, cost 100 at 1e-4: halfway in log error is cost 10
    assert cost_on_front([1.0, 100.0], [1e-2, 1e-4], 1e-3) == pytest.approx(10.0)
    assert math.isnan(cost_on_front([1.0, 100.0], [1e-2, 1e-4], 1e-5))  # no extrapolation


def test_cost_ratio_is_four_for_the_synthetic_power_laws() -> None:
    h = 1.0 / np.array([16.0, 32.0, 64.0])
    corrected = (1e-5 / h**3, h**2)
    standard = (0.5e-5 / h**3, 4 * h**2)
    rows = cost_ratio(corrected, standard)
    # overlap of the error ranges: corrected 1/64² .. 1/16², standard 4/64² .. 4/16²
    assert rows[0][0] == pytest.approx(4 / 64**2) and rows[-1][0] == pytest.approx(1 / 16**2)
    assert [ratio for *_, ratio in rows] == pytest.approx([4.0] * len(rows))


def test_order_fit_of_an_error_proportional_to_h_squared_is_two() -> None:
    h = np.array([1 / 16, 1 / 32, 1 / 64, 1 / 128])
    assert fit_order(h, 3.0 * h**2) == pytest.approx(2.0)
    assert fit_order(h, 3.0 * h**2 * (1 + 0.05 * np.array([1, -1, 1, -1]))) == pytest.approx(2.0, abs=0.1)
    assert math.isnan(fit_order([0.1, 0.1], [1.0, 2.0]))  # one spacing: no slope


def test_synthetic_campaign_front_cheapest_table_ratio_and_orders(tmp_path: Path) -> None:
    table = read_campaign(synthetic_campaign(tmp_path / "synthetic"))
    assert table.error == "speed_l1_error" and len(table.runs) == 12
    runs = table.runs

    def label(index: int) -> tuple:
        return int(runs.loc[index, "nx"]), runs.loc[index, "operators"]

    fronts = analysis.fronts(table)
    # by hand: standard nx 16, then corrected 16, 32, 64; standard 32 and 64 only tie an error
    assert [label(i) for i in fronts["all"].rows] == [(16, "standard"), (16, "corrected"), (32, "corrected"), (64, "corrected")]
    assert [label(i) for i in fronts["standard"].rows] == [(16, "standard"), (32, "standard"), (64, "standard")]
    cheapest = analysis.cheapest_table(table)
    assert [(level, None if i is None else label(i)) for level, i in cheapest] == [
        (1e-1, (16, "standard")), (1e-2, (16, "corrected")), (1e-3, (32, "corrected")), (1e-4, None)]
    ratios = analysis.family_cost_ratio(fronts)
    assert ratios and [ratio for *_, ratio in ratios] == pytest.approx([4.0] * len(ratios))
    fits = analysis.order_fits(table)
    assert {(fit.family, fit.label) for fit in fits} == {("corrected", "scheme=implicit2"), ("standard", "scheme=implicit2")}
    assert [fit.order for fit in fits] == pytest.approx([2.0, 2.0])


def test_a_physics_sweep_gets_no_speed_front(tmp_path: Path) -> None:
    table = read_campaign(synthetic_campaign(tmp_path / "synthetic"))
    assert analysis.is_method_sweep(table)
    table.swept = [*table.swept, "Re"]  # a swept Reynolds number: different problems, no one front
    assert not analysis.is_method_sweep(table)


def test_a_sweep_with_fewer_than_three_ok_runs_is_a_stability_study(tmp_path: Path) -> None:
    """6 ok runs make a speed front; with all but 2 marked diverged there is no front to draw."""
    table = read_campaign(synthetic_campaign(tmp_path / "synthetic"))
    assert len(analysis.ok_runs(table)) == 6 and analysis.is_method_sweep(table)
    ok = table.runs.index[table.runs["status"] == "ok"]
    table.runs.loc[ok[2:], "status"] = "diverged"
    assert not analysis.is_method_sweep(table)


def test_a_scene_with_trends_gets_its_diagnostics_plotted_against_porosity(tmp_path) -> None:
    from ekflow.reports.build import build_report

    data = {
        "name": "electrodes",
        "scene": "random_electrode",
        "parameters": {"size": 24},
        "sweep": {"grid": {"porosity": [0.5, 0.7], "zeta": [-1.0, -4.0]}},
        "output": str(tmp_path / "electrodes"),
    }
    campaign = validate_document(Document(data=data, source="electrodes.yaml"), output=tmp_path / "electrodes")
    runs = expand_runs(campaign)
    entries = {}
    for run in runs:
        porosity, zeta = run.parameters["porosity"], run.parameters["zeta"]
        entries[run.key] = {"status": "ok", "diagnostics": {
            "wall_time": 1.0, "porosity": porosity, "permeability": porosity**3 / 100,
            "electroosmotic_mobility": -zeta * porosity, "formation_factor": porosity**-1.5}}
    folder = tmp_path / "electrodes"
    folder.mkdir()
    campaign_dataset(campaign, runs, entries, {"Conventions": "CF-1.11"}).to_netcdf(folder / "campaign.nc")
    table = read_campaign(folder)
    assert table.trend_axis == "porosity" and table.trends == ("permeability", "electroosmotic_mobility", "formation_factor")
    outcome = build_report([folder], tmp_path / "report")
    figure = outcome.sections[0].figures["trends"]
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert "electrodes_trends.png" in outcome.report.read_text()


def test_a_campaign_whose_runs_are_all_pending_is_reported(tmp_path: Path) -> None:
    """A campaign stopped before its first run ended: no diagnostics at all, every run listed as pending."""
    from ekflow.reports.build import build_report

    folder = tmp_path / "stopped"
    data = {"name": "stopped", "scene": "taylor_green", "parameters": {}, "sweep": {"grid": {"nx": [16, 32]}}, "output": str(folder)}
    campaign = validate_document(Document(data=data, source="stopped.yaml"), output=folder)
    runs = expand_runs(campaign)
    folder.mkdir()
    campaign_dataset(campaign, runs, {}, {"Conventions": "CF-1.11"}).to_netcdf(folder / "campaign.nc")
    text = build_report([folder], tmp_path / "report").report.read_text()
    assert "2 runs (2 pending); swept `nx`; no run has ended yet." in text
    assert text.count("| pending |") == 2
