"""What a campaign folder knows about its runs, and which run files can be trusted.

While ``ekflow run`` works, each run that ends is one line appended to ``journal.jsonl``
(flushed at once, so a killed driver leaves it; fsynced at most every
:data:`JOURNAL_SYNC_SECONDS` and when the journal closes, so that a task of many tiny runs
does not wait for the disk once per run: a line a power cut loses costs only a re-read of
that run's file, below), so the driver's cost per run does not grow with the campaign; ``manifest.json`` and ``campaign.nc`` are written whole once, at the end (and by
``ekflow collect``), after which the journal is emptied. What is known about a run is its
manifest entry, replaced by its latest journal line.

Nothing recorded is trusted blindly: a run's entry carries the sha256 and size of its file,
computed by the worker that wrote it, and :func:`inspect_folder` checks every file against
them. A file without a recorded checksum (the driver was killed before it recorded it, or an
older folder) is opened and read whole instead, then checksummed. So the record can always be
rebuilt from the run files, and a truncated or altered file is reported and run again.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, TextIO

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.store import Layout, finite, read_manifest, summarize_dataset
from ekflow.storage import file_checksum


#: Longest time a journal line waits for its fsync while more lines come.
JOURNAL_SYNC_SECONDS = 0.2


class Journal:
    """``OUTPUT/journal.jsonl``, opened once and appended to, one run's entry per line.

    ``clock`` (seconds, monotonic) decides when lines are fsynced together.
    """

    def __init__(self, layout: Layout, clock: Callable[[], float] = time.monotonic) -> None:
        self.path = layout.journal
        self._clock = clock
        self._stream: TextIO | None = None
        self._synced_at = -float("inf")
        self._unsynced = False

    def append(self, entry: dict[str, Any]) -> None:
        """Add ``entry`` as one line, flushed (after a SIGKILL it is still there); fsync it unless one was done within :data:`JOURNAL_SYNC_SECONDS`."""
        if self._stream is None:
            self._stream = open(self.path, "a", encoding="utf-8")
        self._stream.write(json.dumps(finite(entry), separators=(",", ":")) + "\n")
        self._stream.flush()
        self._unsynced = True
        now = self._clock()
        if now - self._synced_at >= JOURNAL_SYNC_SECONDS:
            self.sync(now)

    def sync(self, now: float | None = None) -> None:
        """fsync the lines appended since the last one (``now``: the monotonic clock, if just read)."""
        if self._stream is not None and self._unsynced:
            os.fsync(self._stream.fileno())
            self._synced_at, self._unsynced = self._clock() if now is None else now, False

    def close(self) -> None:
        """fsync and close the file (it stays on disk until the manifest holds its entries)."""
        if self._stream is not None:
            self.sync()
            self._stream.close()
            self._stream = None


def read_journal(layout: Layout) -> dict[str, dict[str, Any]]:
    """The latest journal line of each run key; a line torn by a killed driver is skipped.

    A skipped line costs nothing: its run's file is then read and checksummed instead.
    """
    try:
        text = layout.journal.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return {}
    except OSError as error:
        raise CampaignError(f"{layout.journal}: cannot read the journal: {error.strerror or error}") from None
    entries: dict[str, dict[str, Any]] = {}
    for line in text.splitlines():
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("key"), str) and isinstance(entry.get("status"), str):
            entries[entry["key"]] = entry
    return entries


def known_entries(layout: Layout, warn: TextIO | None = None) -> dict[str, dict[str, Any]]:
    """Every run's last recorded entry: the manifest's, replaced by the journal's.

    A manifest that cannot be used (edited into another shape) is ignored, with one line on
    ``warn``: the run files are the results, and the record is rebuilt from them.
    """
    try:
        manifest = read_manifest(layout) or {}
    except CampaignError as error:
        if warn is not None:
            print(f"warning: {error}; rebuilding it from the run files", file=warn)
        manifest = {}
    known = {entry["key"]: entry for entry in manifest.get("runs", [])}
    known.update(read_journal(layout))
    return known


@dataclass
class FolderState:
    """What :func:`inspect_folder` found.

    Parameters
    ----------
    finished
        Runs whose file is there and checked, with their entries (``sha256`` and ``size``
        included): done, whatever their status.
    unfinished
        The last entry of runs that ended without a file (a timeout, a lost worker, out of
        memory): they are run again.
    problems
        Runs whose recorded file is missing, or whose file is corrupt or unreadable, with
        why, in one line: they are run again.
    discovered
        Keys among ``finished`` whose entry was rebuilt from the file just now.
    """

    finished: dict[str, dict[str, Any]] = field(default_factory=dict)
    unfinished: dict[str, dict[str, Any]] = field(default_factory=dict)
    problems: dict[str, str] = field(default_factory=dict)
    discovered: list[str] = field(default_factory=list)


def inspect_folder(layout: Layout, keys: Iterable[str], known: dict[str, dict[str, Any]]) -> FolderState:
    """Check the run file of each of ``keys`` against what is ``known`` about it.

    Parameters
    ----------
    layout
        The output folder.
    keys
        The campaign's run keys.
    known
        :func:`known_entries`.
    """
    state = FolderState()
    for key in keys:
        entry = known.get(key)
        path = layout.run_file(key)
        relative = layout.relative(path)
        if not path.is_file():
            if entry is not None and entry.get("file_written"):
                state.problems[key] = f"{relative} is missing"
            elif entry is not None:
                state.unfinished[key] = entry
            continue
        if entry is not None and entry.get("file_written") and entry.get("sha256"):
            problem = _checksum_problem(path, relative, entry)
            if problem is None:
                state.finished[key] = entry
            else:
                state.problems[key] = problem
            continue
        summary, problem = read_run_file(layout, key)
        if summary is None:
            state.problems[key] = problem or f"{relative} cannot be read"
        else:
            state.finished[key] = {**(entry or {}), **summary, "key": key}
            state.discovered.append(key)
    return state


def read_run_file(layout: Layout, key: str) -> tuple[dict[str, Any] | None, str | None]:
    """Open ``runs/<key>.nc``, read every value, and return its entry with its checksum.

    Returns
    -------
    entry, problem
        The entry (:func:`ekflow.campaigns.store.summarize_dataset` plus ``sha256``,
        ``size`` and ``file_written``) and ``None``; or ``None`` and why the file is not a
        readable run file.
    """
    path = layout.run_file(key)
    entry, problem = read_run_path(path, layout.relative(path))
    return (None, problem) if entry is None else ({**entry, "key": key}, None)


def read_run_path(path: Any, relative: str) -> tuple[dict[str, Any] | None, str | None]:
    """:func:`read_run_file` of the file at ``path`` (``relative``: its path in the output folder), without its key."""
    import xarray as xr

    try:
        digest, size = file_checksum(path)
        with xr.open_dataset(path) as dataset:
            dataset.load()  # a truncated file may open and fail only on its data
            summary = summarize_dataset(dataset, relative)
    except Exception as error:  # noqa: BLE001 - netCDF and HDF5 report damage as many types
        reason = " ".join(str(error).split()) or type(error).__name__
        return None, f"{relative} is corrupt or unreadable ({reason[:200]})"
    if "status" not in dataset.attrs:
        return None, f"{relative} is not a run file (no status attribute)"
    return {**summary, "file_written": True, "sha256": digest, "size": size}, None


def _checksum_problem(path: Any, relative: str, entry: dict[str, Any]) -> str | None:
    try:
        digest, size = file_checksum(path)
    except OSError as error:
        return f"{relative} cannot be read ({error.strerror or error})"
    if size != entry.get("size"):
        return f"{relative} is corrupt: {size} bytes, {entry.get('size')} when it was written"
    if digest != entry.get("sha256"):
        return f"{relative} is corrupt: its sha256 differs from the one recorded when it was written"
    return None
