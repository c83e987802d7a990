"""ekflow report of a discharge campaign: trends against each swept parameter (clogged runs
count as results), series per run from the run files, the final label maps of the lowest and
highest Da, and a note instead of a crash where a run file is missing or unreadable.

The campaign is three tiny ``li_air_discharge`` runs (16 x 16 voxels, E = 0) run in this
process and collected as ``ekflow run`` would, so no dask cluster is needed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ekflow.campaigns.collect import campaign_dataset
from ekflow.campaigns.expand import expand_runs
from ekflow.campaigns.schema import validate_document
from ekflow.campaigns.yamlsafe import Document
from ekflow.reports import analysis, build_report, read_campaign
from ekflow.reports.table import result_runs
from ekflow.scenes.scene import run_scene
from ekflow.storage import write_netcdf_atomically

FIXED = {"size": 16, "grain_radius": 0.12, "porosity": 0.7, "t_end": 24.0}
# Da 0.3 reaches t_end (ok), 3 and 30 clog: about 8 s for the three runs
DA, DT, OUTPUT_EVERY = [0.3, 3.0, 30.0], [4.0, 1.0, 0.5], [6.0, 2.0, 1.0]


@pytest.fixture(scope="module")
def campaign_folder(tmp_path_factory) -> Path:
    """A collected three-run discharge campaign (Da, dt, output_every zipped), with its run files."""
    folder = tmp_path_factory.mktemp("discharge") / "discharge"
    data = {"name": "discharge", "scene": "li_air_discharge", "parameters": FIXED,
            "sweep": {"zip": {"Da": DA, "dt": DT, "output_every": OUTPUT_EVERY}}, "output": str(folder)}
    campaign = validate_document(Document(data=data, source="discharge.yaml"), output=folder)
    runs = expand_runs(campaign)
    entries = {}
    for run in runs:
        dataset, result = run_scene("li_air_discharge", run.parameters)
        path = f"runs/{run.key}.nc"
        write_netcdf_atomically(dataset, folder / path)
        diagnostics = {**result.diagnostics, "wall_time": float(dataset["wall_time"])}
        entries[run.key] = {"status": result.status, "reason": result.reason, "path": path, "file_written": True,
                            "diagnostics": {name: float(value) for name, value in diagnostics.items()}}
    campaign_dataset(campaign, runs, entries, {"Conventions": "CF-1.11"}).to_netcdf(folder / "campaign.nc")
    return folder


def _copy(folder: Path, target: Path) -> Path:
    shutil.copytree(folder, target)
    return target


def test_the_tiny_runs_clog_and_count_as_results(campaign_folder: Path) -> None:
    table = read_campaign(campaign_folder)
    # the trend figures take clogged runs as results: all three runs are plotted
    assert len(result_runs(table.runs)) == 3
    assert list(table.runs.sort_values("Da")["status"]) == ["ok", "clogged", "clogged"]
    # dt and output_every are zipped with the trend axis Da: they restate it, no panel of their own
    assert analysis.parameter_axes(table) == ["Da"]
    assert analysis.extreme_runs(table) == [int(table.runs["Da"].idxmin()), int(table.runs["Da"].idxmax())]


def test_report_writes_series_and_label_maps_and_mentions_them(campaign_folder: Path, tmp_path: Path) -> None:
    outcome = build_report([campaign_folder], tmp_path / "report")
    figures = outcome.sections[0].figures
    assert {"trends", "series", "maps"} <= set(figures)
    for kind in ("trends", "series", "maps"):
        assert figures[kind].is_file() and figures[kind].stat().st_size > 10_000
    text = outcome.report.read_text()
    assert "figures/discharge_series.png" in text and "figures/discharge_label_maps.png" in text
    assert "Final labels of the runs with the lowest and the highest Da" in text
    assert "- Da 0.3: ok, capacity" in text and "- Da 30: clogged, capacity" in text
    assert "Notes:" not in text


def test_trends_against_each_swept_parameter_clogged_runs_included(tmp_path: Path) -> None:
    # synthetic: Da x porosity x zeta, every run clogged (no run files: no series, no maps, no notes)
    data = {"name": "grid", "scene": "li_air_discharge", "parameters": {"size": 16},
            "sweep": {"grid": {"Da": [0.1, 10.0], "porosity": [0.6, 0.7], "zeta": [-2.0, -4.0]}}, "output": str(tmp_path / "grid")}
    campaign = validate_document(Document(data=data, source="grid.yaml"), output=tmp_path / "grid")
    runs = expand_runs(campaign)
    entries = {run.key: {"status": "clogged", "reason": "clogged", "diagnostics": {
        "wall_time": 1.0, "capacity": run.parameters["porosity"] / (1 + run.parameters["Da"]),
        "clogging_time": 100 / run.parameters["Da"]}} for run in runs}
    folder = tmp_path / "grid"
    folder.mkdir()
    campaign_dataset(campaign, runs, entries, {"Conventions": "CF-1.11"}).to_netcdf(folder / "campaign.nc")
    table = read_campaign(folder)
    assert analysis.parameter_axes(table) == ["Da", "porosity", "zeta"]
    outcome = build_report([folder], tmp_path / "report")
    figures = outcome.sections[0].figures
    assert set(figures) == {"trends", "parameters"}
    assert figures["parameters"].name == "grid_trends_by_parameter.png" and figures["parameters"].stat().st_size > 10_000
    text = outcome.report.read_text()
    assert "of every run that ended ok or clogged, against each swept parameter" in text
    assert "filled markers: ok, hollow: clogged" in text
    assert "runs did not end" not in text and "Notes:" not in text


def test_a_missing_and_an_unreadable_run_file_are_notes(campaign_folder: Path, tmp_path: Path) -> None:
    folder = _copy(campaign_folder, tmp_path / "broken")
    table = read_campaign(folder)
    lowest, highest = (table.runs.loc[index] for index in analysis.extreme_runs(table))
    (folder / lowest["path"]).unlink()
    (folder / highest["path"]).write_bytes(b"not a netCDF file")
    outcome = build_report([folder], tmp_path / "report")
    text = outcome.report.read_text()
    assert "Notes:" in text
    assert f"run file {lowest['key']}.nc is missing" in text
    assert f"run file {highest['key']}.nc is unreadable" in text
    # the middle run still has its series; no run is left for a label map
    assert "series" in outcome.sections[0].figures and "maps" not in outcome.sections[0].figures


def test_a_3d_run_gets_a_note_instead_of_a_label_map(campaign_folder: Path, tmp_path: Path) -> None:
    import numpy as np
    import xarray as xr

    folder = _copy(campaign_folder, tmp_path / "three")
    table = read_campaign(folder)
    lowest = table.runs.loc[analysis.extreme_runs(table)[0]]
    path = folder / lowest["path"]
    dataset = xr.load_dataset(path)
    dataset["z"] = ("particle", np.zeros(dataset.sizes["particle"]))  # the file of a 3D run
    dataset.to_netcdf(path)
    outcome = build_report([folder], tmp_path / "report")
    text = outcome.report.read_text()
    assert "label maps are drawn for 2D runs only; the run at Da 0.3 is 3D" in text
    assert "- Da 30: clogged, capacity" in text and "- Da 0.3:" not in text
