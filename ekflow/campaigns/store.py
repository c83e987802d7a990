"""A campaign's output folder: layout, lock, manifest, provenance, and what is already done.

::

    OUTPUT/
      campaign.yaml     the campaign file, as it was run
      provenance.json   solver version, git commit, package versions, host, command
      manifest.json     every run's status, reason, diagnostics, file and its sha256
      journal.jsonl     one line per run ended since the manifest was written
      campaign.nc       the collected dataset (ekflow.campaigns.collect)
      runs/<key>.nc     one file per run, written by the worker that ran it
      .ekflow-campaign  marks the folder as a campaign output (ekflow.campaigns.paths)
      .lock             held (fcntl.flock) by the one ``ekflow run`` using the folder

Every file is written with :func:`ekflow.storage.write_atomically` (temporary file, fsync,
rename), so a reader, or a rerun after a crash, never sees half of one; the journal is only
ever appended to (:mod:`ekflow.campaigns.records`). The lock is an ``flock``: the kernel drops
it when its process dies, even by SIGKILL, so a crashed campaign never leaves a stale lock.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import importlib.metadata
import json
import math
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any

from ekflow.campaigns.errors import CampaignBusyError, CampaignError
from ekflow.campaigns.paths import LOCK_NAME, MARKER
from ekflow.storage import write_atomically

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

    def run_file(self, key: str) -> Path:
        """``runs/<key>.nc``."""
        return self.runs / f"{key}.nc"

    def relative(self, path: Path) -> str:
        """``path`` relative to the folder, as stored in the manifest and campaign.nc."""
        return Path(path).relative_to(self.root).as_posix()


class FolderLock:
    """An exclusive ``flock`` on ``OUTPUT/.lock`` for the lifetime of one ``ekflow run``.

    Raises
    ------
    CampaignBusyError
        On entry, when another process holds it (one line naming that process).
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self._descriptor: int | None = None

    def __enter__(self) -> "FolderLock":
        self.layout.root.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(self.layout.lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 64, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(descriptor)
            raise CampaignBusyError(
                f"{self.layout.root}: another 'ekflow run' is using this output (pid {holder}); wait for it or stop it"
            ) from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode("ascii"), 0)
        self._descriptor = descriptor
        return self

    def __exit__(self, *exc: object) -> None:
        if self._descriptor is not None:
            os.ftruncate(self._descriptor, 0)
            os.close(self._descriptor)  # closing the descriptor releases the flock
            self._descriptor = None


def lock_holder(layout: Layout) -> str | None:
    """The pid text of the process holding the folder's lock, or ``None`` when none does."""
    try:
        descriptor = os.open(layout.lock, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return os.pread(descriptor, 64, 0).decode("ascii", "replace").strip() or "unknown"
    finally:
        os.close(descriptor)
    return None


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


def remove_stale_temporaries(layout: Layout) -> int:
    """Delete temporary files a killed process left behind; only call while holding the lock.

    A worker killed mid-write leaves ``runs/.<key>.nc.*.tmp``; its run has no file and is
    run again, so the fragment is worthless.
    """
    removed = 0
    for folder in (layout.root, layout.runs):
        if folder.is_dir():
            for stale in folder.glob(".*.tmp"):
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
