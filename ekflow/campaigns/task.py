"""The task every run is on a dask worker: run the scene, write its file, return its summary.

The worker writes ``runs/<key>.nc`` itself, atomically, so a result exists as soon as the run
ends, whatever happens to the campaign process after that, and returns the file's sha256 with
the run's summary, for the campaign's record (:mod:`ekflow.campaigns.records`).

A run that ran out of memory is not a result of its parameters but of the machine: no file is
written, and the summary says ``retryable``, so that the next ``ekflow run`` (on a bigger
machine or cluster) tries it again instead of skipping it as done.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

START_TOPIC = "ekflow-run-start"
OUT_OF_MEMORY = "MemoryError"


def execute_run(scene: str, parameters: dict[str, Any], run_file: str, relative_path: str, command: str) -> dict[str, Any]:
    """Run one scene and write its dataset; called on a worker.

    Parameters
    ----------
    scene, parameters
        The scene and its resolved parameters.
    run_file
        Absolute path of ``runs/<key>.nc`` (the workers see the same file system).
    relative_path
        The same path relative to the output folder, for the manifest.
    command
        The campaign command, recorded in the run's ``history``.

    Returns
    -------
    dict
        The run's manifest entry (:func:`ekflow.campaigns.store.summarize_dataset`, with
        ``sha256``, ``size`` and ``file_written``). Numerical failures are in it
        (``diverged``, ``failed``); only an error writing the file raises, and dask retries it.
    """
    # "begin": the task is executing here, so losing this worker loses this run (a run only
    # queued here is not lost with it). "start", after the imports: the run_timeout clock, as
    # a fresh worker's imports are not the run's time.
    _announce(Path(run_file).stem, "begin")
    from ekflow.campaigns.store import summarize_dataset
    from ekflow.scenes import run_scene
    from ekflow.storage import file_checksum, write_netcdf_atomically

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
    write_netcdf_atomically(dataset, Path(run_file))
    digest, size = file_checksum(run_file)
    return {**summarize_dataset(dataset, relative_path), "file_written": True, "sha256": digest, "size": size}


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
        START_TOPIC, {"key": key, "task": str(task), "phase": phase, "worker": worker.address, "time": time.time()}
    )
