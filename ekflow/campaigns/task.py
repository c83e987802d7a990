"""The task every run is on a dask worker: run the scene, store its file, return its summary.

Where the file is written is the campaign's ``output_mode`` (:data:`OUTPUT_MODES`):

- ``shared``: the worker writes ``runs/<key>.nc`` itself, atomically, so a result exists as
  soon as the run ends, whatever happens to the campaign process after that;
- ``driver``: the worker returns the file's bytes (written to a local temporary file and read
  back) and the campaign process writes them (:func:`ekflow.campaigns.store.store_returned_file`);
  no worker needs to see the output folder;
- ``auto``: ``shared`` on a worker that sees the output folder, ``driver`` on one that does
  not. Seeing it means reading the probe file the campaign process wrote there with this
  invocation's random token (:data:`PROBE_NAME`): a folder of the same name on the worker's
  own disk does not count.

Either way the summary carries the file's sha256 and size, computed here, for the campaign's
record (:mod:`ekflow.campaigns.records`).

A run that ran out of memory is not a result of its parameters but of the machine: no file is
written, and the summary says ``retryable``, so that the next ``ekflow run`` (on a bigger
machine or cluster) tries it again instead of skipping it as done.

Tiny runs go several to a task (:func:`execute_batch`, sized by
:class:`ekflow.campaigns.schedule.Batcher`): one after another, each with its own file
written as it ends, its own announcements and its own summary; an error in one is that run's
``failed`` summary, and the others go on. The ``runs/`` folder is flushed once for the batch
(:func:`ekflow.storage.folder_syncs_together`), before it returns. When dask runs a batch
again because its worker died, the runs whose file this invocation already wrote are not run
again: their summary is read back from the file.
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

START_TOPIC = "ekflow-run-start"
#: whether this process has imported what a run needs (then a run announces "start" alone)
_IMPORTED = False
OUT_OF_MEMORY = "MemoryError"
OUTPUT_MODES = ("auto", "shared", "driver")
PROBE_NAME = ".ekflow-probe"


def execute_run(
    scene: str,
    parameters: dict[str, Any],
    run_file: str,
    relative_path: str,
    command: str,
    output: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run one scene and store its dataset; called on a worker.

    Parameters
    ----------
    scene, parameters
        The scene and its resolved parameters.
    run_file
        Absolute path of ``runs/<key>.nc`` as the campaign process sees it.
    relative_path
        The same path relative to the output folder, for the manifest.
    command
        The campaign command, recorded in the run's ``history``.
    output
        ``{"mode": one of OUTPUT_MODES, "probe": absolute path, "token": text}``; ``None``:
        ``shared`` without a probe.

    Returns
    -------
    dict
        The run's manifest entry (:func:`ekflow.campaigns.store.summarize_dataset`, with
        ``sha256``, ``size``, ``file_written`` and ``written_by``, and in ``driver`` mode the
        file's bytes as ``data``). Numerical failures are in it (``diverged``, ``failed``);
        only an error writing the file raises, and dask retries it.
    """
    # "begin": the task is executing here, so losing this worker loses this run (a run only
    # queued here is not lost with it). "start", after the imports: the run_timeout clock, as
    # a fresh worker's imports are not the run's time. Once this process has imported them,
    # "start" follows at once and alone says both (the campaign process takes a "start" of
    # a run it has not seen begin as its beginning): one message a run instead of two.
    global _IMPORTED
    if not _IMPORTED:
        _announce(Path(run_file).stem, "begin")
    from ekflow.campaigns.store import summarize_dataset
    from ekflow.scenes import run_scene
    from ekflow.storage import file_checksum, write_netcdf_atomically

    _IMPORTED = True

    mode = output_mode_here(output)
    if mode not in ("shared", "driver"):  # output_mode shared, and this worker cannot see the folder
        return {"status": "failed", "reason": mode, "file_written": False}
    pin_numba_threads()
    _announce(Path(run_file).stem, "start")
    dataset, result = run_scene(scene, parameters, command=command)
    if result.status == "failed" and result.reason.split(":")[0] == OUT_OF_MEMORY:
        return {
            "status": "failed",
            "reason": f"out of memory, not kept as a result (the next 'ekflow run' tries it again): {result.reason}",
            "file_written": False,
            "retryable": True,
        }
    summary = summarize_dataset(dataset, relative_path)
    if mode == "driver":
        with tempfile.TemporaryDirectory(prefix="ekflow-run-") as folder:
            local = write_netcdf_atomically(dataset, Path(folder) / Path(run_file).name)
            data = local.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        return {**summary, "file_written": True, "written_by": "driver", "sha256": digest, "size": len(data), "data": data}
    write_netcdf_atomically(dataset, Path(run_file))
    digest, size = file_checksum(run_file)
    return {**summary, "file_written": True, "written_by": "worker", "sha256": digest, "size": size}


def execute_batch(
    task: Any,
    items: list[tuple[str, dict[str, Any], str, str]],
    command: str,
    output: dict[str, str] | None = None,
) -> list[dict[str, Any]]:
    """Run several runs one after another here, each as ``task`` runs one; called on a worker.

    Parameters
    ----------
    task
        The function of one run (:func:`execute_run`).
    items
        ``(scene, parameters, run_file, relative_path)`` of each run, in order.
    command, output
        As :func:`execute_run` takes them; ``output`` is passed on only when given.

    Returns
    -------
    list of dict
        Each run's summary, in order. A run that raised has a ``failed`` summary without a
        file (the next ``ekflow run`` runs it again); one whose file this invocation wrote
        already (a first try of this batch, on a worker that died) has the file's summary.
    """
    from ekflow.storage import folder_syncs_together

    since = _invocation_start(output)
    options = {} if output is None else {"output": output}
    summaries = []
    with folder_syncs_together():  # the runs/ folder flushed once for the batch, before it returns
        for scene, parameters, run_file, relative_path in items:
            done = written_since(run_file, relative_path, since)
            if done is not None:
                summaries.append(done)
                continue
            try:
                summaries.append(task(scene, parameters, run_file, relative_path, command, **options))
            except Exception as error:  # noqa: BLE001 - one run's error must not lose the batch's others
                from ekflow.scenes.scene import failure_reason

                summaries.append({"status": "failed", "reason": failure_reason(error), "file_written": False})
    return summaries


def written_since(run_file: str | Path, relative_path: str, since: int | None) -> dict[str, Any] | None:
    """The summary of ``run_file`` when it was written at or after ``since`` (ns), read back from it; else ``None``.

    ``None`` also when ``since`` is ``None``, or the file is missing or unreadable.
    """
    if since is None:
        return None
    path = Path(run_file)
    try:
        if path.stat().st_mtime_ns < since:
            return None
    except OSError:
        return None
    from ekflow.campaigns.records import read_run_path

    entry, _ = read_run_path(path, relative_path)
    return None if entry is None else {**entry, "written_by": "worker"}


def _invocation_start(output: dict[str, str] | None) -> int | None:
    """When this invocation began, as the output folder's clock says (its probe file's mtime, ns)."""
    probe = (output or {}).get("probe")
    if not probe:
        return None
    try:
        return Path(probe).stat().st_mtime_ns
    except OSError:
        return None


def output_mode_here(output: dict[str, str] | None) -> str:
    """``shared`` or ``driver`` for this worker, or why ``shared`` cannot be (one line).

    Parameters
    ----------
    output
        As :func:`execute_run` takes it.
    """
    if output is None:
        return "shared"
    mode = output.get("mode", "auto")
    if mode == "driver":
        return "driver"
    if output.get("probe") is None or _sees_probe(output["probe"], output.get("token", "")):
        return "shared"
    if mode == "auto":
        return "driver"
    folder = Path(output["probe"]).parent
    return (
        f"output_mode shared: this worker (host {socket.gethostname()}) cannot see the output folder {folder}; "
        "allowed: output_mode driver or auto for workers without a shared file system"
    )


def _sees_probe(path: str, token: str) -> bool:
    try:
        return Path(path).read_text(encoding="utf-8").strip() == token
    except (OSError, UnicodeDecodeError):
        return False


def pin_numba_threads() -> None:
    """Make numba use ``NUMBA_NUM_THREADS`` threads in this worker, whenever numba was imported.

    A worker process may import numba (through the campaign's own ``__main__``) before the
    nanny sets the variable; numba then sized its configuration from the inherited value.
    """
    wanted = os.environ.get("NUMBA_NUM_THREADS")
    if not wanted:
        return
    import numba

    try:
        numba.config.reload_config()  # takes the variable while no thread pool is running
    except RuntimeError:  # a pool of another size already runs: use part of it
        pass
    numba.set_num_threads(max(1, min(int(wanted), numba.config.NUMBA_NUM_THREADS)))


def _announce(key: str, phase: str) -> None:
    """Tell the campaign process that this run reached ``phase`` now, and where."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except ValueError:  # not on a dask worker (a test calling the task directly)
        return
    task = worker.get_current_task()  # the dask key: one attempt of the run, not another
    worker.log_event(
        START_TOPIC,
        {
            "key": key,
            "task": str(task),
            "phase": phase,
            "worker": worker.address,
            "slurm_job": os.environ.get("SLURM_JOB_ID", ""),
            "time": time.time(),
        },
    )
