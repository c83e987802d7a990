"""``OUTPUT/campaign.nc``: every run of a campaign in one xarray Dataset.

One dimension per grid parameter, with its values as coordinate, and a ``run`` dimension for
the zipped rows (the zipped parameters are coordinates along it). Each run's 0-d diagnostics,
its ``status`` (``pending`` until it has finished), ``reason``, ``failed_step``, ``key`` and
the ``path`` of its file, relative to the campaign folder (:func:`open_campaign` makes it
absolute). It is rewritten, atomically, after every run, so a partial campaign can be opened.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import xarray as xr

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.expand import Run
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.store import Layout, finished_entries, read_manifest
from ekflow.storage import write_netcdf_atomically

RUN_DIMENSION = "run"
PER_RUN_VARIABLES = ("status", "reason", "failed_step", "key", "path")
STATUSES = ("pending", "ok", "clogged", "diverged", "failed")


def campaign_attributes(campaign: Campaign, command: str) -> dict[str, str]:
    """The provenance attributes of ``campaign.nc``, worked out once per command (git is slow)."""
    from ekflow.provenance import provenance

    return provenance(f"ekflow campaign {campaign.name}: scene {campaign.scene}", command)


def campaign_dataset(
    campaign: Campaign, runs: Sequence[Run], entries: dict[str, dict[str, Any]], attributes: dict[str, str]
) -> xr.Dataset:
    """The collected dataset of ``runs`` from their manifest ``entries`` (missing: pending).

    Parameters
    ----------
    campaign, runs
        The campaign and its expansion (:func:`ekflow.campaigns.expand.expand_runs`).
    entries
        Manifest entries by run key (``status``, ``reason``, ``failed_step``, ``path``,
        ``diagnostics``, ``variables``).
    attributes
        :func:`campaign_attributes` (CF and provenance).
    """
    dimensions = list(campaign.grid) + ([RUN_DIMENSION] if campaign.zip else [])
    shape = tuple(len(values) for values in campaign.grid.values()) + (
        (len(next(iter(campaign.zip.values()))),) if campaign.zip else ()
    )
    taken = set(dimensions) | set(campaign.zip) | set(PER_RUN_VARIABLES)
    names: dict[str, str] = {}  # diagnostic -> variable name, renamed where it clashes
    variable_attributes: dict[str, dict[str, str]] = {}
    for entry in entries.values():
        for name in entry.get("diagnostics", {}):
            names.setdefault(name, f"{name}_diagnostic" if name in taken else name)
        variable_attributes.update(entry.get("variables", {}))
    status = np.full(shape, "pending", dtype=object)
    reason = np.full(shape, "", dtype=object)
    key = np.full(shape, "", dtype=object)
    path = np.full(shape, "", dtype=object)
    failed_step = np.full(shape, -1, dtype=np.int64)
    values = {variable: np.full(shape, np.nan) for variable in names.values()}
    for run in runs:
        where = run.grid_index + ((run.zip_index,) if run.zip_index is not None else ())
        key[where] = run.key
        entry = entries.get(run.key)
        if entry is None:
            continue
        status[where] = entry["status"]
        reason[where] = entry.get("reason", "")
        path[where] = entry.get("path", "") if entry.get("file_written") else ""
        failed_step[where] = -1 if entry.get("failed_step") is None else int(entry["failed_step"])
        for name, value in entry.get("diagnostics", {}).items():
            values[names[name]][where] = np.nan if value is None else float(value)
    coordinates: dict[str, Any] = {name: (name, _coordinate(values_)) for name, values_ in campaign.grid.items()}
    if campaign.zip:
        coordinates[RUN_DIMENSION] = (RUN_DIMENSION, np.arange(shape[-1]))
        coordinates.update({name: (RUN_DIMENSION, _coordinate(values_)) for name, values_ in campaign.zip.items()})
    variables: dict[str, Any] = {
        "status": (dimensions, status, {"long_name": "how the run ended", "flag_meanings": " ".join(STATUSES)}),
        "reason": (dimensions, reason, {"long_name": "why the run did not end ok"}),
        "failed_step": (dimensions, failed_step, {"long_name": "step at which the run diverged (-1: none)"}),
        "key": (dimensions, key, {"long_name": "content hash of scene, parameters and solver version"}),
        "path": (dimensions, path, {"long_name": "run file, relative to the campaign folder"}),
    }
    for name, variable in names.items():
        described = dict(variable_attributes.get(name, {"units": "1", "long_name": name.replace("_", " ")}))
        variables[variable] = (dimensions, values[variable], described)
    dataset = xr.Dataset(variables, coords=coordinates)
    for name in campaign.grid:
        dataset[name].attrs["long_name"] = f"swept parameter {name} (grid)"
    for name in campaign.zip:
        dataset[name].attrs["long_name"] = f"swept parameter {name} (zip)"
    counts = {state: int((status == state).sum()) for state in STATUSES}
    dataset.attrs.update(attributes)
    dataset.attrs.update(
        campaign=campaign.name,
        scene=campaign.scene,
        parameters=json.dumps(campaign.parameters),
        sweep=json.dumps({"grid": campaign.grid, "zip": campaign.zip}),
        runs=len(runs),
        **{f"runs_{state}": count for state, count in counts.items()},
    )
    return dataset


def _coordinate(values: Sequence[Any]) -> np.ndarray:
    """A coordinate of typed values; ``None`` (a derived default) as NaN or ``"none"``."""
    if any(value is None for value in values):
        if all(value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)) for value in values):
            return np.array([math.nan if value is None else float(value) for value in values])
        return np.array(["none" if value is None else str(value) for value in values], dtype=object)
    if all(isinstance(value, str) for value in values):
        return np.array(values, dtype=object)
    return np.array(values)


def write_campaign_dataset(layout: Layout, dataset: xr.Dataset) -> Path:
    """Write ``OUTPUT/campaign.nc`` atomically."""
    return write_netcdf_atomically(dataset, layout.collected)


def collect_folder(output: Path | str, command: str = "ekflow collect") -> tuple[xr.Dataset, Path]:
    """Rebuild ``OUTPUT/campaign.nc`` from the run files and the manifest.

    The run files are read for every run that has one (they are the results); runs without
    one keep their manifest status (a timeout, a lost worker) or are ``pending``.

    Returns
    -------
    dataset, path
        The collected dataset and where it was written.

    Raises
    ------
    CampaignError
        ``output`` is not a campaign folder (no ``campaign.yaml``).
    """
    from ekflow.campaigns.expand import expand_runs
    from ekflow.campaigns.yamlsafe import load_document
    from ekflow.campaigns.schema import validate_document

    layout = Layout(output)
    if not layout.campaign_file.is_file():
        raise CampaignError(f"{output}: not a campaign folder (no campaign.yaml); give the output of 'ekflow run'")
    campaign = validate_document(load_document(layout.campaign_file))
    runs = expand_runs(campaign)
    manifest = read_manifest(layout) or {}
    entries = {entry["key"]: entry for entry in manifest.get("runs", []) if entry.get("status") in STATUSES[1:]}
    # Only a file read here counts as written: a manifest that says so without a file lies.
    entries = {key: {**entry, "file_written": False} for key, entry in entries.items()}
    entries.update(finished_entries(layout, [run.key for run in runs], None))
    dataset = campaign_dataset(campaign, runs, entries, campaign_attributes(campaign, command))
    return dataset, write_campaign_dataset(layout, dataset)


def open_campaign(output: Path | str) -> xr.Dataset:
    """Open a campaign's collected dataset, ``OUTPUT/campaign.nc``, with absolute run paths.

    Parameters
    ----------
    output
        The campaign's output folder (or its ``campaign.nc``).

    Returns
    -------
    xarray.Dataset
        Loaded into memory (the file may be replaced while a campaign runs); ``path`` holds
        each run file's absolute path, empty where the run has none.
    """
    output = Path(output)
    folder = output.parent if output.suffix == ".nc" else output
    dataset = xr.load_dataset(folder / "campaign.nc")
    absolute = np.vectorize(lambda text: str((folder / text).resolve()) if text else "", otypes=[object])
    dataset["path"] = dataset["path"].copy(data=absolute(dataset["path"].values.astype(object)))
    dataset["path"].attrs["long_name"] = "run file (absolute path)"
    return dataset


def open_run(path: Path | str) -> xr.Dataset:
    """Open one run's dataset (``OUTPUT/runs/<key>.nc``, e.g. a ``path`` of :func:`open_campaign`).

    Returns
    -------
    xarray.Dataset
        Opened lazily (particle fields load on first use); close it, or use ``with``.
    """
    return xr.open_dataset(Path(path))
