"""The process local workers are forked from, started before the campaign process's own imports.

Local workers are forked from one process that has imported the solver, xarray and dask once
(``multiprocessing``'s forkserver, :data:`WORKER_PRELOAD`), rather than each importing them
anew; they are not forked from the campaign process, whose dask threads are running. Those
imports (numba and its start-up, scipy, xarray, dask) take longer than the campaign
process's own, which leave xarray to its end (``python benchmarks/campaign.py --timeline``
shows both), so ``ekflow run`` starts the forkserver first (:func:`start_forkserver`, from
this module, which imports only the standard library), and the two import side by side on
two cores; the cluster that starts later forks its workers from a server that is ready.

The forkserver keeps the environment it starts with: ``NUMBA_NUM_THREADS`` comes to each
worker through its nanny (:mod:`ekflow.campaigns.clusters`), and glibc's malloc keeps its own
adaptive thresholds there (:data:`ekflow.campaigns.clusters.GLIBC_DEFAULTS`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from multiprocessing import forkserver

#: What the forkserver imports once for every local worker, in order: a run's imports, then
#: numba's own start-up (:mod:`ekflow.campaigns.worker_numba`). The campaign process does not
#: import the scipy modules of this list (only runs need them: surfaces, images) nor xarray
#: until its end; ``dask.array`` is what xarray imports when a run builds its dataset.
WORKER_PRELOAD = (
    "distributed", "numpy", "scipy", "numba", "xarray", "dask.array", "pyamg", "scipy.spatial", "scipy.ndimage",
    "ekflow.scenes", "ekflow.storage", "ekflow.campaigns.task", "ekflow.campaigns.worker_numba",
)
#: The resource tracker's warning filter (see :func:`start_forkserver`).
TRACKER_QUIET = "ignore::UserWarning:multiprocessing.resource_tracker"


def start_forkserver() -> None:
    """Start the forkserver with :data:`WORKER_PRELOAD`, without waiting for its imports.

    Nothing is done when it runs already; dask's nannies later use the same server (its
    preload list, which dask sets too, only counts before the server starts).
    """
    # A worker killed in the middle of a run (Ctrl-C: its nanny kills it after 4 s) leaves its
    # semaphores to multiprocessing's resource tracker, which removes them and says so in a
    # warning when the campaign exits. The tracker, started with the server, takes its
    # warning filters from these flags.
    if TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(TRACKER_QUIET)
    multiprocessing.get_context("forkserver").set_forkserver_preload(list(WORKER_PRELOAD))
    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        forkserver.ensure_running()
        return
    # Ctrl-C reaches the whole process group; the server ignores it only once its imports are
    # done, and a KeyboardInterrupt in them would print a traceback. An ignored signal stays
    # ignored across exec (a blocked one does not: the spawn unblocks it), so the server starts
    # ignoring it (its workers do anyway: warmup.dask_setup), and this process then takes its
    # own handler back; a Ctrl-C in the few milliseconds of the spawn is lost.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


def stop_forkserver() -> None:
    """Stop the forkserver at once, if one runs: nothing more will be forked from it.

    For a campaign on SLURM or a remote scheduler, and when ``ekflow run`` exits: a server
    still importing would otherwise hold the command's standard output open (it inherits it)
    until its imports end, and a pipe reading it would wait that long.
    """
    server = forkserver._forkserver
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGTERM)
    # the standard library's own stop (what its tests use): closes the "alive" pipe, reaps it
    stop = getattr(server, "_stop", None)
    if stop is not None:
        stop()
