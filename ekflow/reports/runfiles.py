"""What the report reads from the run files: time series and final label maps.

``campaign.nc`` holds 0-d data only; the series (dimension ``time``) and the particle fields
are in each run's own file, ``OUTPUT/<path>`` (``path`` of the campaign table, relative to
the campaign folder), else ``OUTPUT/runs/<key>.nc``. Only runs that ended with a result
(:func:`~ekflow.reports.table.is_result`) are read. A file that is missing or unreadable is
skipped with a note for the report: one bad run file never stops the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ekflow.reports.table import CampaignTable, parameter_label, result_runs

#: The series the report plots against time, where the run files have them.
PLOTTED_SERIES = ("porosity", "current")
#: Labels saved at several times: the run's labels change (a deposit grows), so its final
#: label map is worth a figure; a static image's labels are its input.
EVOLVING_LABELS = "snapshot_label"


@dataclass
class LabelMap:
    """The final labels of one run: particle positions (n, dim) and their labels (n,)."""

    points: np.ndarray
    label: np.ndarray

    @property
    def dim(self) -> int:
        """Space dimension of the run."""
        return int(self.points.shape[1])


@dataclass
class RunSeries:
    """The time series of the result runs, by row index of the campaign table, and notes."""

    series: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def names(self) -> list[str]:
        """The plotted series that at least one run has, in :data:`PLOTTED_SERIES` order."""
        present = {name for values in self.series.values() for name in values}
        return [name for name in PLOTTED_SERIES if name in present]


def run_file(table: CampaignTable, row: pd.Series) -> Path | None:
    """The file of one run: its recorded ``path``, else ``runs/<key>.nc``; ``None`` if neither is recorded or present."""
    recorded = str(row.get("path", "") or "")
    if recorded and recorded != "nan":
        return table.folder / recorded
    key = str(row.get("key", "") or "")
    candidate = table.folder / "runs" / f"{key}.nc"
    return candidate if key and candidate.is_file() else None


def read_series(table: CampaignTable, names: tuple[str, ...] = PLOTTED_SERIES) -> RunSeries:
    """``time`` and the series ``names`` of every result run whose file has them.

    Returns
    -------
    RunSeries
        The series by row index; a note for each run file that is recorded but missing or
        unreadable. Runs without a recorded file (a synthetic campaign) are passed over
        without a note unless some other run's file could be read.
    """
    outcome, unrecorded = RunSeries(), []
    for index, row in result_runs(table.runs).iterrows():
        path = run_file(table, row)
        if path is None:
            unrecorded.append(index)
            continue
        values, problem = _open(path, lambda dataset: _series_of(dataset, names))
        if problem is not None:
            outcome.notes.append(f"run {_describe(table, row)}: {problem}; its series are left out")
        elif values:
            outcome.series[int(index)] = values
    if outcome.series and unrecorded:
        outcome.notes.append(f"{len(unrecorded)} result runs have no run file recorded; their series are left out")
    return outcome


def has_evolving_labels(table: CampaignTable, row: pd.Series) -> bool:
    """Whether the run's file has final labels and labels saved over time (:data:`EVOLVING_LABELS`)."""
    path = run_file(table, row)
    if path is None:
        return False
    present, problem = _open(path, lambda dataset: "label" in dataset and EVOLVING_LABELS in dataset)
    return problem is None and bool(present)


def read_labels(table: CampaignTable, row: pd.Series) -> tuple[LabelMap | None, str | None]:
    """The final label map of one run, or ``(None, why not)``."""
    path = run_file(table, row)
    if path is None:
        return None, f"run {_describe(table, row)}: no run file recorded"
    labels, problem = _open(path, _labels_of)
    if problem is not None:
        return None, f"run {_describe(table, row)}: {problem}"
    if labels is None:
        return None, f"run {_describe(table, row)}: its file has no label field"
    return labels, None


def _open(path: Path, read):
    """``(read(dataset), None)``, or ``(None, why the file could not be read)``."""
    if not path.is_file():
        return None, f"run file {path.name} is missing"
    try:
        with xr.open_dataset(path) as dataset:
            return read(dataset), None
    # any error reading one file (truncated, not netCDF, a variable of the wrong shape) is
    # that run's problem: it is noted, and the rest of the report goes on
    except Exception as error:  # noqa: BLE001
        return None, f"run file {path.name} is unreadable ({type(error).__name__}: {' '.join(str(error).split())[:120]})"


def _series_of(dataset: xr.Dataset, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The series ``names`` and their ``time``: dimension ``t`` (older ekflow files: ``time``)."""
    dimension = next((name for name in ("t", "time") if name in dataset.dims and name in dataset.variables), None)
    if dimension is None:
        return {}
    found = {name: dataset[name].values.astype(float) for name in names if name in dataset and dataset[name].dims == (dimension,)}
    return {"time": dataset[dimension].values.astype(float), **found} if found else {}


def _labels_of(dataset: xr.Dataset) -> LabelMap | None:
    if "label" not in dataset:
        return None
    axes = [axis for axis in "xyz" if axis in dataset]
    points = np.stack([dataset[axis].values.astype(float) for axis in axes], axis=1)
    return LabelMap(points, dataset["label"].values.astype(int))


def _describe(table: CampaignTable, row: pd.Series) -> str:
    """``key (Da=0.1 zeta=-2)``: which run a note is about."""
    label = parameter_label(row, table.swept)
    return f"{row.get('key', '?')} ({label})" if label else str(row.get("key", "?"))
