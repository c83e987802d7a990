"""A collected campaign (``OUTPUT/campaign.nc``) as one flat table of runs.

One row per run: every parameter of the scene (swept values, the campaign's fixed values, the
scene's defaults for the rest), ``status``, ``reason``, ``failed_step``, ``wall_time`` and every
0-d diagnostic. The report's tables and trend figures work on this table only; the series and
label maps read the run files (:mod:`~ekflow.reports.runfiles`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import xarray as xr

PER_RUN = ("status", "reason", "failed_step", "key", "path")


class ReportError(ValueError):
    """Bad input to ``ekflow report``: one line, exit 2, nothing written."""


@dataclass
class CampaignTable:
    """One campaign's runs and what the report needs to know about it.

    Parameters
    ----------
    name, scene, folder
        The campaign's name, its scene and its output folder.
    runs
        One row per run (see the module docstring).
    swept
        The swept parameter names, grid then zip.
    error
        The scene's error diagnostic, ``None`` when it has none or no run reported it.
    error_description
        Its one-line meaning.
    stability_error
        The scene's error on the scale of its initial state (``Scene.stability_diagnostic``),
        listed next to ``error`` in stability tables; ``None`` when it has none.
    trend_axis, trends
        The scene's ``trend_axis`` and those of its ``trend_diagnostics`` that the runs
        report (empty when it declares none).
    zipped
        The swept parameters of ``sweep.zip`` (a subset of ``swept``): they change together.
    """

    name: str
    scene: str
    folder: Path
    runs: pd.DataFrame
    swept: list[str]
    error: str | None
    error_description: str
    stability_error: str | None = None
    trend_axis: str = ""
    trends: tuple[str, ...] = ()
    zipped: tuple[str, ...] = ()


def read_campaign(folder: Path | str) -> CampaignTable:
    """Read ``folder/campaign.nc`` into a :class:`CampaignTable`.

    Raises
    ------
    ReportError
        The folder has no readable ``campaign.nc`` or it is not a collected campaign.
    """
    from ekflow.scenes import SCENES
    from solver.registry import UnknownNameError

    folder = Path(folder)
    path = folder / "campaign.nc" if folder.suffix != ".nc" else folder
    if not path.is_file():
        raise ReportError(f"OUTPUT: {str(folder)!r} has no campaign.nc; give a folder written by 'ekflow run' (or 'ekflow collect')")
    try:
        dataset = xr.load_dataset(path)
    except (OSError, ValueError) as error:
        raise ReportError(f"OUTPUT: cannot read {path}: {' '.join(str(error).split())}") from None
    for needed in ("scene", "campaign", "sweep", "parameters"):
        if needed not in dataset.attrs:
            raise ReportError(f"OUTPUT: {path} has no {needed!r} attribute; it is not a campaign.nc of 'ekflow run'")
    try:
        scene = SCENES[dataset.attrs["scene"]]
    except UnknownNameError as error:
        raise ReportError(f"OUTPUT: {path}: {error}") from None
    sweep = json.loads(dataset.attrs["sweep"])
    swept = list(sweep.get("grid", {})) + list(sweep.get("zip", {}))
    fixed = json.loads(dataset.attrs["parameters"])
    runs = _flatten(dataset)
    # the resolved values of what the campaign did not sweep: its fixed values, else the defaults
    resolved = scene.resolve(fixed)
    for name, value in resolved.items():
        if name not in runs.columns:
            runs[name] = value
    runs = runs.reset_index(drop=True)
    error = scene.error_diagnostic if scene.error_diagnostic in runs.columns else None
    return CampaignTable(
        name=str(dataset.attrs["campaign"]),
        scene=scene.name,
        folder=path.parent,
        runs=runs,
        swept=swept,
        error=error,
        error_description=scene.error_description,
        stability_error=scene.stability_diagnostic if scene.stability_diagnostic in runs.columns else None,
        trend_axis=scene.trend_axis if scene.trend_axis in runs.columns else "",
        trends=tuple(name for name in scene.trend_diagnostics if name in runs.columns),
        zipped=tuple(sweep.get("zip", {})),
    )


def _flatten(dataset: xr.Dataset) -> pd.DataFrame:
    """Every data variable over the campaign's dimensions as columns, one row per run."""
    frame = dataset.to_dataframe().reset_index()
    if "run" in frame.columns and "run" not in dataset.attrs.get("sweep", ""):
        frame = frame.drop(columns="run")
    for name in ("status", "reason", "key", "path"):
        if name in frame.columns:
            frame[name] = frame[name].astype(str)
    return frame


def is_result(runs: pd.DataFrame) -> pd.Series:
    """Whether each run ended with a result: a status of :data:`~ekflow.scenes.scene.RESULT_STATUSES`
    (``ok``, or a physical end such as ``clogged``), the one definition every part of the report uses."""
    from ekflow.scenes.scene import RESULT_STATUSES

    return runs["status"].isin(RESULT_STATUSES)


def result_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs that ended with a result (:func:`is_result`)."""
    return runs[is_result(runs)]


def result_words(runs: pd.DataFrame) -> str:
    """How the report names a result: ``ok``, or ``ok or clogged`` where some run clogged."""
    from ekflow.scenes.scene import RESULT_STATUSES

    present = [state for state in RESULT_STATUSES[1:] if (runs["status"] == state).any()]
    return " or ".join(["ok", *present])


def parameter_label(row: pd.Series, names: list[str]) -> str:
    """``nx=32 scheme=implicit2``: the given parameters of one run."""
    return " ".join(f"{name}={_short(row[name])}" for name in names if name in row.index)


def _short(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
