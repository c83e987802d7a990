"""``OUTPUT/campaign.nc``: every run of a campaign in one xarray Dataset.

One dimension per grid parameter, with its values as coordinate, and a ``run`` dimension for
the zipped rows (the zipped parameters are coordinates along it). Each run's 0-d diagnostics,
its ``status`` (``pending`` until it has finished), ``reason``, ``failed_step``, ``key`` and
the ``path`` of its file, relative to the campaign folder (:func:`open_campaign` makes it
absolute). It is written, atomically, with ``manifest.json`` (:func:`write_results`) when an
``ekflow run`` ends, however it ends, and by ``ekflow collect`` (:func:`collect_folder`) at
any time, also while a campaign runs: both cost time in proportion to the campaign, so they
are not redone after every run.

The file follows CF-1.11 (checked by the IOOS compliance-checker in the tests): ``status`` is
text for reading and ``status_flag`` the same as CF flags (``flag_values``,
``flag_meanings``); coordinates carry ``long_name``, the swept parameters' ``units``, and no
``_FillValue``. A diagnostic named like a swept parameter (``dt`` when ``dt`` is swept) is
left out when it equals the parameter in every run (the coordinate holds it), and is kept as
``NAME_diagnostic`` when it differs.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.expand import Run
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.records import inspect_folder, known_entries
from ekflow.campaigns.store import Layout, write_json_atomically
from ekflow.storage import file_checksum, write_netcdf_atomically

RUN_DIMENSION = "run"
PER_RUN_VARIABLES = ("status", "status_flag", "reason", "failed_step", "key", "path")
STATUSES = ("pending", "ok", "clogged", "diverged", "failed")

if TYPE_CHECKING:
    import xarray as xr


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
    repeats_parameter = {name: name in taken for name in names}  # stays True while it equals the parameter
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
            if repeats_parameter[name]:
                repeats_parameter[name] = _same_number(value, run.swept.get(name))
    for name, repeated in repeats_parameter.items():
        if repeated:
            del values[names.pop(name)]
    coordinates: dict[str, Any] = {name: (name, _coordinate(values_)) for name, values_ in campaign.grid.items()}
    if campaign.zip:
        coordinates[RUN_DIMENSION] = (RUN_DIMENSION, np.arange(shape[-1]), {"long_name": "row of the zipped parameters"})
        coordinates.update({name: (RUN_DIMENSION, _coordinate(values_)) for name, values_ in campaign.zip.items()})
    flags = np.zeros(shape, dtype=np.int8)
    for code, state in enumerate(STATUSES):
        flags[status == state] = code
    variables: dict[str, Any] = {
        "status": (dimensions, status, {"long_name": "how the run ended", "comment": f"one of: {', '.join(STATUSES)}"}),
        "status_flag": (
            dimensions,
            flags,
            {
                "long_name": "how the run ended",
                "flag_values": np.arange(len(STATUSES), dtype=np.int8),
                "flag_meanings": " ".join(STATUSES),
            },
        ),
        "reason": (dimensions, reason, {"long_name": "why the run did not end ok"}),
        "failed_step": (dimensions, failed_step, {"long_name": "step at which the run diverged (-1: none)", "units": "1"}),
        "key": (dimensions, key, {"long_name": "content hash of scene, parameters and solver version"}),
        "path": (dimensions, path, {"long_name": "run file, relative to the campaign folder"}),
    }
    for name, variable in names.items():
        described = dict(variable_attributes.get(name, {"units": "1", "long_name": name.replace("_", " ")}))
        variables[variable] = (dimensions, values[variable], described)
    import xarray as xr  # on use: `ekflow run` needs xarray only for campaign.nc, at its end (docs/performance.md, "Start-up")

    dataset = xr.Dataset(variables, coords=coordinates)
    for section, swept in (("grid", campaign.grid), ("zip", campaign.zip)):
        for name in swept:
            dataset[name].attrs.update(_parameter_attributes(campaign.scene, name, section))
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


def _same_number(value: Any, parameter: Any) -> bool:
    """Whether a diagnostic's ``value`` is the swept ``parameter``'s (to rounding)."""
    if value is None or parameter is None or isinstance(parameter, (str, bool)):
        return False
    try:
        return math.isclose(float(value), float(parameter), rel_tol=1e-12, abs_tol=0.0)
    except (TypeError, ValueError):
        return False


def _parameter_attributes(scene_name: str, name: str, section: str) -> dict[str, str]:
    """``long_name`` and, for a number, ``units`` of a swept parameter's coordinate."""
    from ekflow.scenes import SCENES

    attributes = {"long_name": f"swept parameter {name} ({section})"}
    try:
        parameter = SCENES[scene_name].parameter(name)
    except (KeyError, ValueError):
        return attributes
    if parameter.kind in (int, float):
        attributes["units"] = parameter.units
    if parameter.description:
        attributes["comment"] = parameter.description
    return attributes


def _coordinate(values: Sequence[Any]) -> np.ndarray:
    """A coordinate of typed values; ``None`` (a derived default) as NaN or ``"none"``."""
    if any(value is None for value in values):
        if all(value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)) for value in values):
            return np.array([math.nan if value is None else float(value) for value in values])
        return np.array(["none" if value is None else str(value) for value in values], dtype=object)
    if all(isinstance(value, str) for value in values):
        return np.array(values, dtype=object)
    return np.array(values)


def load_writer() -> None:
    """Import what :func:`write_results` needs, so that a campaign's end does not wait for it.

    ``ekflow run`` imports xarray only for ``campaign.nc``, and xarray imports dask.array on
    the first dataset it builds; the campaign process does both on a thread of its own while
    the runs go (:mod:`ekflow.campaigns.execute`; docs/performance.md, "Start-up").
    """
    import netCDF4  # noqa: F401 - write_netcdf_atomically's library
    import xarray as xr

    xr.Dataset({"status": ("run", np.zeros(1, np.int8))})  # the first dataset's own imports


def run_entry(run: Run, summary: dict[str, Any]) -> dict[str, Any]:
    """A run's manifest entry: its place in the sweep and what ``summary`` says of its end.

    ``sha256`` and ``size`` are those of its file when it has one; ``retryable`` marks an end
    that says nothing about the parameters (out of memory), which the next run tries again.
    """
    return {
        "index": run.index,
        "key": run.key,
        "swept": run.swept,
        "status": summary.get("status", "failed"),
        "reason": summary.get("reason", ""),
        "failed_step": summary.get("failed_step"),
        "wall_time": summary.get("wall_time"),
        "path": summary.get("path", ""),
        "file_written": bool(summary.get("file_written", False)),
        "written_by": summary.get("written_by"),
        "sha256": summary.get("sha256"),
        "size": summary.get("size"),
        "retryable": bool(summary.get("retryable", False)),
        "diagnostics": summary.get("diagnostics", {}),
        "variables": summary.get("variables", {}),
    }


def write_results(
    layout: Layout,
    campaign: Campaign,
    runs: Sequence[Run],
    entries: dict[str, dict[str, Any]],
    attributes: dict[str, str],
) -> xr.Dataset:
    """Write ``campaign.nc``, then ``manifest.json`` naming every run and campaign.nc's sha256.

    Parameters
    ----------
    layout, campaign, runs
        The output folder, the campaign and its runs.
    entries
        Manifest entries by key (:func:`run_entry`); a run without one is ``pending``.
    attributes
        :func:`campaign_attributes`.

    Returns
    -------
    xarray.Dataset
        The collected dataset written.
    """
    dataset = campaign_dataset(campaign, runs, entries, attributes)
    write_netcdf_atomically(dataset, layout.collected)
    digest, size = file_checksum(layout.collected)
    manifest = {
        "campaign": campaign.name,
        "scene": campaign.scene,
        "campaign_nc": {"sha256": digest, "size": size},
        "runs": [entries.get(run.key) or run_entry(run, {"status": "pending"}) for run in runs],
    }
    write_json_atomically(layout.manifest, manifest)
    return dataset


def collected_is_current(layout: Layout, manifest: dict[str, Any] | None) -> bool:
    """Whether ``campaign.nc`` is the file the manifest recorded (not truncated, not replaced)."""
    recorded = (manifest or {}).get("campaign_nc")
    if not isinstance(recorded, dict) or not layout.collected.is_file():
        return False
    try:
        digest, size = file_checksum(layout.collected)
    except OSError:
        return False
    return recorded.get("sha256") == digest and recorded.get("size") == size


@dataclass
class FolderStatus:
    """A campaign folder as :func:`folder_status` found it.

    Parameters
    ----------
    layout, campaign, runs
        The folder, the campaign file it holds, and its runs.
    entries
        Every run's entry by key, from its checked file or its record (``pending`` without
        either; a run whose file is not trusted is ``pending`` with why as its reason).
    problems
        The runs whose file is missing or corrupt: key, and why in one line.
    """

    layout: Layout
    campaign: Campaign
    runs: list[Run]
    entries: dict[str, dict[str, Any]]
    problems: dict[str, str] = field(default_factory=dict)


def folder_status(output: Path | str) -> FolderStatus:
    """Every run of the campaign folder ``output``, each run file checked against its record.

    Raises
    ------
    CampaignError
        ``output`` is not a campaign folder (no ``campaign.yaml``).
    """
    from ekflow.campaigns.expand import expand_runs
    from ekflow.campaigns.schema import validate_document
    from ekflow.campaigns.yamlsafe import load_document

    layout = Layout(output)
    if not layout.campaign_file.is_file():
        raise CampaignError(f"{output}: not a campaign folder (no campaign.yaml); give the output of 'ekflow run'")
    # The file's output was confined when it ran; its output is this folder, wherever it is now.
    campaign = validate_document(load_document(layout.campaign_file), output=layout.root)
    runs = expand_runs(campaign)
    state = inspect_folder(layout, [run.key for run in runs], known_entries(layout))
    entries: dict[str, dict[str, Any]] = {}
    for run in runs:
        if run.key in state.finished:
            entries[run.key] = run_entry(run, state.finished[run.key])
        elif run.key in state.problems:
            entries[run.key] = run_entry(run, {"status": "pending", "reason": state.problems[run.key]})
        elif run.key in state.unfinished:
            entries[run.key] = run_entry(run, {**state.unfinished[run.key], "file_written": False})
    return FolderStatus(layout, campaign, runs, entries, state.problems)


def collect_folder(
    output: Path | str, command: str = "ekflow collect"
) -> tuple[xr.Dataset, Path, dict[str, str]]:
    """Rebuild ``OUTPUT/campaign.nc`` and ``manifest.json`` from the run files and the record.

    Every run file is checked (:func:`folder_status`) and only a good one counts: a run whose
    file is missing, corrupt or unreadable is ``pending`` here, with why as its ``reason``,
    and is run again by the next ``ekflow run``. A run that ended without a file keeps its
    recorded status (a timeout, a lost worker).

    Returns
    -------
    dataset, path, problems
        The collected dataset, where it was written, and the runs whose file is not trusted
        (key: why, one line each).

    Raises
    ------
    CampaignError
        ``output`` is not a campaign folder (no ``campaign.yaml``).
    OSError
        The folder cannot be written (read-only, full).
    """
    status = folder_status(output)
    attributes = campaign_attributes(status.campaign, command)
    dataset = write_results(status.layout, status.campaign, status.runs, status.entries, attributes)
    return dataset, status.layout.collected, status.problems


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
    import xarray as xr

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
    import xarray as xr

    return xr.open_dataset(Path(path))
