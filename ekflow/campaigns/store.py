"""A campaign's output folder: layout, lock, manifest, provenance, and what is already done.

::

    OUTPUT/
      campaign.yaml     the campaign file, as it was run
      provenance.json   solver version, git commit, package versions, host, command
      manifest.json     every run's status, reason, diagnostics, file and its sha256
      journal.jsonl     one line per run ended since the manifest was written
      campaign.nc       the collected dataset (ekflow.campaigns.collect)
      runs/<key>.nc     one file per run, written by the worker that ran it (output_mode
                        shared) or by the campaign process from the bytes it returned (driver)
      .ekflow-probe     this invocation's token: a worker that reads it sees the folder
      .ekflow-campaign  marks the folder as a campaign output (ekflow.campaigns.paths)
      .lock             held by the one ``ekflow run`` using the folder (ekflow.campaigns.lock)

Every file is written with :func:`ekflow.storage.write_atomically` (temporary file, fsync,
rename), so a reader, or a rerun after a crash, never sees half of one; the journal is only
ever appended to (:mod:`ekflow.campaigns.records`). The lock (:mod:`ekflow.campaigns.lock`) is
a lock file with its holder's pid, host and heartbeat, which holds on NFS; one left by a killed
campaign is taken over by the next ``ekflow run``.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.lock import CampaignLock
from ekflow.campaigns.lock import lock_holder as folder_lock_holder
from ekflow.campaigns.paths import LOCK_NAME, MARKER
from ekflow.campaigns.task import PROBE_NAME
from ekflow.storage import file_checksum, write_atomically, write_bytes_atomically

FINAL_STATUSES = ("ok", "clogged", "diverged", "failed")
PACKAGES = ("numpy", "scipy", "numba", "pyamg", "xarray", "netCDF4", "dask", "distributed", "pyyaml", "dask-jobqueue")


class Layout:
    """The paths of a campaign's output folder ``root``."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.runs = self.root / "runs"
        self.campaign_file = self.root / "campaign.yaml"
        self.provenance = self.root / "provenance.json"
        self.manifest = self.root / "manifest.json"
        self.journal = self.root / "journal.jsonl"
        self.marker = self.root / MARKER
        self.collected = self.root / "campaign.nc"
        self.lock = self.root / LOCK_NAME
        self.probe = self.root / PROBE_NAME

    def run_file(self, key: str) -> Path:
        """``runs/<key>.nc``."""
        return self.runs / f"{key}.nc"

    def relative(self, path: Path) -> str:
        """``path`` relative to the folder, as stored in the manifest and campaign.nc."""
        return Path(path).relative_to(self.root).as_posix()


class FolderLock(CampaignLock):
    """The campaign lock (:class:`ekflow.campaigns.lock.CampaignLock`) of ``layout``'s folder.

    Raises
    ------
    CampaignBusyError
        On entry, when a live process holds it (one line naming that process and its host).
    """

    def __init__(self, layout: Layout, **options: Any) -> None:
        super().__init__(layout.lock, **options)
        self.layout = layout


def lock_holder(layout: Layout) -> str | None:
    """``pid N on host H`` of the ``ekflow run`` holding the folder's lock, or ``None`` when none does."""
    return folder_lock_holder(layout.lock)


def write_text_atomically(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` with :func:`ekflow.storage.write_atomically`."""
    return write_atomically(path, lambda temporary: temporary.write_text(text, encoding="utf-8"))


def write_json_atomically(path: Path, data: Any) -> Path:
    """Standard JSON (NaN and infinities as ``null``), atomically."""
    return write_text_atomically(path, json.dumps(finite(data), indent=1) + "\n")


def finite(value: Any) -> Any:
    """``value`` with every non-finite float made ``None``: standard JSON has no NaN."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(item) for item in value]
    return value


def store_returned_file(layout: Layout, key: str, summary: dict[str, Any]) -> dict[str, Any]:
    """Write the run file a worker returned (``output_mode`` driver); the summary without its bytes.

    The bytes go through :func:`ekflow.storage.write_atomically`, and the file on disk is
    checked against the sha256 and size the worker computed: a mismatch (damage in transit or
    on the disk) removes the file and makes the run ``failed`` without a file, so the next
    ``ekflow run`` runs it again. A summary without ``data`` is returned as it is.

    Raises
    ------
    OSError
        The file could not be written (a full disk, a read-only folder).
    """
    data = summary.get("data")
    if data is None:
        return summary
    kept = {name: value for name, value in summary.items() if name != "data"}
    path = write_bytes_atomically(layout.run_file(key), data)
    digest, size = file_checksum(path)
    if (digest, size) != (kept.get("sha256"), kept.get("size")):
        path.unlink(missing_ok=True)
        return {
            **kept,
            "status": "failed",
            "reason": f"{layout.relative(path)}: the file written differs from the dataset the worker returned (sha256)",
            "file_written": False,
        }
    return kept


def remove_stale_temporaries(layout: Layout) -> int:
    """Delete temporary files a killed process left behind; only call while holding the lock.

    A worker killed mid-write leaves ``runs/.<key>.nc.*.tmp``; its run has no file and is
    run again, so the fragment is worthless. The lock's own temporaries (``..lock.*``) are
    left alone: another process may be writing one to ask for the lock.
    """
    removed = 0
    for folder in (layout.root, layout.runs):
        if folder.is_dir():
            for stale in folder.glob(".*.tmp"):
                if stale.name.startswith(f".{layout.lock.name}."):
                    continue
                stale.unlink(missing_ok=True)
                removed += 1
    return removed


def read_manifest(layout: Layout) -> dict[str, Any] | None:
    """The manifest, or ``None`` when the folder has none.

    Raises
    ------
    CampaignError
        A manifest that is not valid JSON, or not a mapping whose ``runs`` is a list of
        entries each with a text ``key`` and ``status`` (it is only ever written atomically,
        so this means someone edited it). One line.
    """
    try:
        manifest = json.loads(layout.manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error)
        raise CampaignError(f"{layout.manifest}: cannot read the manifest: {reason}") from None
    runs = manifest.get("runs") if isinstance(manifest, dict) else None
    if not isinstance(runs, list) or not all(
        isinstance(entry, dict) and isinstance(entry.get("key"), str) and isinstance(entry.get("status"), str)
        for entry in runs
    ):
        raise CampaignError(
            f"{layout.manifest}: not a campaign manifest; allowed: a mapping whose runs is a list of entries "
            "with key and status ('ekflow collect' rebuilds it from the run files)"
        )
    return manifest


def summarize_dataset(dataset: Any, path: str) -> dict[str, Any]:
    """A run's manifest entry from its dataset: status, reason, step, wall time, diagnostics.

    Parameters
    ----------
    dataset
        A run dataset (docs/design.md, "A run's dataset").
    path
        The run file, relative to the output folder.
    """
    diagnostics: dict[str, Any] = {}
    variables: dict[str, dict[str, str]] = {}
    for name, variable in dataset.data_vars.items():
        if variable.ndim == 0 and variable.dtype.kind in "biuf":
            value = variable.values.item()
            diagnostics[str(name)] = value
            variables[str(name)] = {
                "units": str(variable.attrs.get("units", "1")),
                "long_name": str(variable.attrs.get("long_name", name)),
            }
    failed_step = int(dataset.attrs.get("failed_step", -1))
    return {
        "status": str(dataset.attrs.get("status", "failed")),
        "reason": str(dataset.attrs.get("reason", "")),
        "failed_step": None if failed_step < 0 else failed_step,
        "wall_time": float(diagnostics.get("wall_time", math.nan)),
        "path": path,
        "diagnostics": diagnostics,
        "variables": variables,
    }


def provenance_record(command: str, source: str) -> dict[str, Any]:
    """Solver version, git commit, package versions, host and command of this invocation."""
    import solver
    from ekflow.provenance import git_commit

    versions = {}
    for package in PACKAGES:
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {
        "solver_version": solver.__version__,
        "git_commit": git_commit(),
        "packages": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "host": socket.gethostname(),
        "cpu_count": os.cpu_count(),
        "started": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": command,
        "campaign_file": source,
    }
