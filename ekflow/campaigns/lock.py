"""The campaign lock: one ``ekflow run`` per output folder, on local disks and on NFS.

``OUTPUT/.lock`` is a small JSON record, ``{"pid", "host", "started", "token", ...}``, put in
place whole: it is written to a unique file beside it (:func:`ekflow.storage.write_atomically`)
and hard-linked to ``.lock``. ``link(2)`` fails with ``EEXIST`` when the lock is there, and is
atomic on NFS as on a local disk (the ``O_EXCL`` notes of ``open(2)``; where a file system has
no hard links, an ``O_EXCL`` create is used instead). ``fcntl.flock`` is not used: NFS
clients emulate it with byte-range locks that need a working lock manager, and a lock file
needs none.

The holder refreshes the file's modification time every :data:`HEARTBEAT` seconds (on NFS the
server sets it, so the hosts' clocks need not agree), and checks the record is still its own.
Another process judges the lock:

- held, when the record names this host and a process that runs with the recorded start
  time, or another host and the heartbeat is younger than :data:`STALE_AFTER`;
- stale otherwise (its process died, even by SIGKILL, or its host stopped beating): it is
  taken over after a one-line notice. Only one taker at a time: the takeover itself holds
  ``.lock.takeover``, made the same way.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import socket
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any, TextIO

from ekflow.campaigns.errors import CampaignBusyError
from ekflow.storage import write_atomically

HEARTBEAT = 10.0
STALE_AFTER = 60.0
TAKEOVER_SUFFIX = ".takeover"
# An empty lock file younger than this is one being written (the O_EXCL fallback).
EMPTY_GRACE = 2.0


def _process_start(pid: int) -> float | None:
    """The start time of process ``pid`` on this host, or ``None`` when it does not run."""
    import psutil

    try:
        return psutil.Process(pid).create_time()
    except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
        return None


def read_record(path: Path) -> tuple[dict[str, Any] | None, float | None]:
    """The lock record at ``path`` and the age of its heartbeat in seconds; ``(None, None)`` when absent.

    A record that is not JSON (a ``.lock`` left by an older ekflow, which wrote a bare pid or
    nothing) is read as its pid on this host, or as no holder at all.
    """
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
        age = max(0.0, time.time() - path.stat().st_mtime)
    except FileNotFoundError:
        return None, None
    try:
        record = json.loads(text)
    except ValueError:
        record = {"pid": int(text.strip()), "host": socket.gethostname()} if text.strip().isdigit() else {}
    return (record if isinstance(record, dict) else {}), age


def holder_alive(record: dict[str, Any], age: float, stale_after: float = STALE_AFTER) -> bool:
    """Whether the process a lock ``record`` names still holds it (see the module's text).

    Parameters
    ----------
    record, age
        :func:`read_record`.
    stale_after
        Seconds without a heartbeat after which another host's lock is stale.
    """
    host, pid = record.get("host"), record.get("pid")
    if host == socket.gethostname():
        if not isinstance(pid, int):
            return False
        started = _process_start(pid)
        recorded = record.get("pid_start")
        return started is not None and (recorded is None or abs(started - float(recorded)) < 1.0)
    if not host:  # empty: being written by an O_EXCL create, or left by an older ekflow
        return age < EMPTY_GRACE
    return age < stale_after


def describe(record: dict[str, Any]) -> str:
    """``pid 123 on host node7``."""
    return f"pid {record.get('pid', '?')} on host {record.get('host', '?')}"


class CampaignLock:
    """``OUTPUT/.lock`` held for the lifetime of one ``ekflow run`` (a context manager).

    Parameters
    ----------
    path
        The lock file (:attr:`ekflow.campaigns.store.Layout.lock`).
    heartbeat, stale_after
        Seconds between two heartbeats, and without one before another host's lock is stale.
    notice
        Where the one-line notice of a stale lock taken over goes (default stderr).

    Raises
    ------
    CampaignBusyError
        On entry, when a live process holds it: one line naming its pid and host.
    """

    def __init__(
        self, path: Path, *, heartbeat: float = HEARTBEAT, stale_after: float = STALE_AFTER, notice: TextIO | None = None
    ) -> None:
        self.path = Path(path)
        self.heartbeat, self.stale_after = heartbeat, stale_after
        self.notice = notice
        self.token = uuid.uuid4().hex
        self.lost: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "CampaignLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        record = self._record()
        for _ in range(5):
            if _create(self.path, record):
                self._thread = threading.Thread(target=self._beat, name="ekflow-lock-heartbeat", daemon=True)
                self._thread.start()
                return self
            held, age = read_record(self.path)
            if held is None:  # released between the two looks
                continue
            if holder_alive(held, age, self.stale_after):
                raise CampaignBusyError(
                    f"{self.path.parent}: another 'ekflow run' is using this output ({describe(held)}, "
                    f"heartbeat {age:.0f} s ago); wait for it or stop it"
                )
            self._take_over(held, age)
        raise CampaignBusyError(f"{self.path.parent}: the lock {self.path} keeps changing hands; try again")

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        held, _ = read_record(self.path)
        if held is not None and held.get("token") == self.token:
            self.path.unlink(missing_ok=True)

    def _record(self) -> dict[str, Any]:
        return {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "pid_start": _process_start(os.getpid()),
            "started": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "token": self.token,
            "heartbeat_s": self.heartbeat,
            "command": " ".join(sys.argv),
        }

    def _take_over(self, stale: dict[str, Any], age: float) -> None:
        """Remove the stale lock ``stale``, unless another taker is at it or it changed meanwhile."""
        guard = self.path.with_name(self.path.name + TAKEOVER_SUFFIX)
        guard_record = {"pid": os.getpid(), "host": socket.gethostname(), "token": self.token}
        if not _create(guard, guard_record):
            other, guard_age = read_record(guard)
            # a taker that died within its few milliseconds of takeover leaves the guard
            if other is not None and (guard_age or 0.0) < self.stale_after:
                raise CampaignBusyError(f"{self.path.parent}: another 'ekflow run' is taking over its stale lock; try again")
            guard.unlink(missing_ok=True)
            return
        try:
            again, _ = read_record(self.path)
            if again is not None and again.get("token") == stale.get("token") and again.get("pid") == stale.get("pid"):
                if not stale.get("host"):
                    whose, why = "of no process", "it is empty (an older ekflow's, released)"
                else:
                    whose = f"of {describe(stale)}"
                    why = "its process is gone" if stale.get("host") == socket.gethostname() else f"no heartbeat for {age:.0f} s"
                print(f"ekflow: taking over the stale lock {self.path} {whose}: {why}", file=self.notice or sys.stderr, flush=True)
                self.path.unlink(missing_ok=True)
        finally:
            guard.unlink(missing_ok=True)

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat):
            held, _ = read_record(self.path)
            if held is None or held.get("token") != self.token:
                self.lost = f"taken over by {describe(held)}" if held else "removed"
                print(f"ekflow: warning: the lock {self.path} was {self.lost}; another 'ekflow run' may write this output", file=sys.stderr, flush=True)
                return
            try:
                os.utime(self.path)
            except OSError:
                pass  # a missed beat; the next one comes in `heartbeat` seconds


def _create(path: Path, record: dict[str, Any]) -> bool:
    """Put ``record`` at ``path`` whole, only if nothing is there; whether it was put."""
    unique = path.with_name(f"{path.name}.{record['token']}")
    write_atomically(unique, lambda temporary: temporary.write_text(json.dumps(record) + "\n", encoding="utf-8"))
    try:
        os.link(unique, path)
        return True
    except FileExistsError:
        # NFS: a lost reply to a link that succeeded reads as EEXIST; the link count tells
        return os.stat(unique).st_nlink == 2
    except OSError as error:
        if error.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        return _create_exclusive(path, unique)
    finally:
        unique.unlink(missing_ok=True)


def _create_exclusive(path: Path, unique: Path) -> bool:
    """The ``O_EXCL`` fallback of :func:`_create` for file systems without hard links."""
    try:
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    try:
        os.write(descriptor, unique.read_bytes())
        os.fsync(descriptor)
    finally:
        os.close(descriptor)
    return True


def lock_holder(path: Path, stale_after: float = STALE_AFTER) -> str | None:
    """``pid N on host H`` of the live process holding the lock at ``path``, or ``None``."""
    record, age = read_record(path)
    if record is None or not holder_alive(record, age or 0.0, stale_after):
        return None
    return describe(record)
