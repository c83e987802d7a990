"""A campaign's output folder: layout, lock, manifest, provenance, and what is already done.

::

    OUTPUT/
      campaign.yaml     the campaign file, as it was run
      provenance.json   solver version, git commit, package versions, host, command
      manifest.json     every run's status, reason, diagnostics and file
      campaign.nc       the collected dataset (ekflow.campaigns.collect)
      runs/<key>.nc     one file per run, written by the worker that ran it
      .lock             held (fcntl.flock) by the one ``ekflow run`` using the folder

Every file is written to a temporary file and renamed into place, so a reader, or a rerun
after a crash, never sees half of one. The lock is an ``flock``: the kernel drops it when
its process dies, even by SIGKILL, so a crashed campaign never leaves a stale lock behind.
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
import tempfile
from pathlib import Path
from typing import Any, Iterable

from ekflow.campaigns.errors import CampaignBusyError, CampaignError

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
        self.collected = self.root / "campaign.nc"
        self.lock = self.root / ".lock"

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
    """Write ``text`` beside ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def write_json_atomically(path: Path, data: Any) -> Path:
    """Standard JSON (NaN and infinities as ``null``), atomically."""
    return write_text_atomically(path, json.dumps(_finite(data), indent=1) + "\n")


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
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
        A manifest that is not valid JSON (it is only ever written atomically, so this means
        someone edited it).
    """
    try:
        return json.loads(layout.manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as error:
        raise CampaignError(f"{layout.manifest}: cannot read the manifest: {error}") from None


def summarize_dataset(dataset: Any, path: str) -> dict[str, Any]:
    """A run's manifest entry from its dataset: status, reason, step, wall time, diagnostics.

    Parameters
    ----------
    dataset
        A run dataset (DESIGN.md, "A run's dataset").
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


def summarize_file(layout: Layout, key: str) -> dict[str, Any] | None:
    """The manifest entry of ``runs/<key>.nc``, or ``None`` when it is missing or unreadable."""
    import xarray as xr

    path = layout.run_file(key)
    if not path.is_file():
        return None
    try:
        with xr.open_dataset(path) as dataset:
            return summarize_dataset(dataset, layout.relative(path))
    except (OSError, ValueError, KeyError):
        return None


def finished_entries(layout: Layout, keys: Iterable[str], manifest: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """The runs among ``keys`` that have a result file, with their entries.

    A run with a file is done, whatever its status: ``ok``, ``diverged`` and a ``failed``
    raised by the scene are what the same parameters give again. A run without a file (a
    timeout, a lost worker, never started) is not done and is run again. The manifest's
    entry is trusted when its file exists; a file the manifest does not know (the campaign
    process was killed after a worker wrote it) is read.
    """
    known = {entry["key"]: entry for entry in (manifest or {}).get("runs", []) if entry.get("file_written")}
    finished: dict[str, dict[str, Any]] = {}
    for key in keys:
        path = layout.run_file(key)
        entry = known.get(key)
        if entry is not None and path.is_file():
            finished[key] = entry
            continue
        summary = summarize_file(layout, key)
        if summary is not None:
            finished[key] = {**summary, "key": key, "file_written": True}
    return finished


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
