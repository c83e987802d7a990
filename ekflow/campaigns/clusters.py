"""The dask clusters a campaign runs on: local processes, a remote scheduler, or SLURM jobs.

A worker's numba thread pool is sized when it is first launched, from ``NUMBA_NUM_THREADS``.
Local workers get the variable through the nanny's ``env`` (set in the worker process before
it starts working, and again at every restart) and pin numba to it before each run
(:func:`ekflow.campaigns.task.pin_numba_threads`); SLURM jobs export it in their job script.
Not through ``distributed.nanny.pre-spawn-environ``: the nanny writes those variables into its
own process's ``os.environ`` and never restores them, and with local workers that process is
the campaign's, whose own numba then refuses to compile ("Cannot set NUMBA_NUM_THREADS to a
different value once the threads have been launched").

Nothing listens beyond this machine unless the campaign asks: a local cluster's scheduler,
workers and dashboard bind ``cluster.host``, 127.0.0.1 by default, and a SLURM cluster's
dashboard too. A SLURM scheduler must be reachable from the compute nodes, so it binds
``cluster.host`` when given and otherwise where ``dask_jobqueue`` puts it (the machine's
network interface).
"""

from __future__ import annotations

import contextlib
import os
from typing import Any, Iterator

from ekflow.campaigns.schema import ClusterSpec, default_workers

NUMBA_THREADS_VARIABLE = "NUMBA_NUM_THREADS"
LOOPBACK = "127.0.0.1"
DASHBOARD_PORT = 8787
DEFAULT_DASHBOARD = f"{LOOPBACK}:{DASHBOARD_PORT}"
# dask's SpecCluster closes a worker's nanny for good when, lost-worker-timeout (15 s) after
# the worker left, no worker of its name is there: a worker restarted for a timeout and lost
# again (another timeout, a crash) just then would leave the cluster a worker short.
KEEP_NANNIES = {"distributed.deploy.lost-worker-timeout": "1000 days"}


def local_cluster(
    workers: int,
    threads_per_worker: int,
    *,
    retries: int,
    dashboard_address: str = DEFAULT_DASHBOARD,
    host: str = LOOPBACK,
) -> Any:
    """A ``distributed.LocalCluster`` of worker processes with ``NUMBA_NUM_THREADS`` set.

    Parameters
    ----------
    workers, threads_per_worker
        Processes, and threads (dask's and numba's) in each.
    retries
        How many times a run whose worker dies is started again (``allowed-failures``).
    dashboard_address
        Where the dashboard listens (``"127.0.0.1:0"``: any free port; a bare ``":0"`` binds
        ``host``).
    host
        The address the scheduler and the workers listen on.
    """
    import dask
    from distributed import LocalCluster

    threads = str(threads_per_worker)
    with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            host=host,
            dashboard_address=_on_host(dashboard_address, host),
            env={NUMBA_THREADS_VARIABLE: threads},
        )


def slurm_cluster(spec: ClusterSpec, *, retries: int, dashboard_address: str | None = None) -> Any:
    """A ``dask_jobqueue.SLURMCluster`` for ``spec.slurm``; no job is submitted until scaled.

    Each job has ``cores`` cores split into ``cores / threads_per_worker`` worker processes,
    and its script exports ``NUMBA_NUM_THREADS=threads_per_worker`` before they start.
    """
    import dask
    from dask_jobqueue import SLURMCluster

    settings = spec.slurm
    threads = spec.threads_per_worker
    options: dict[str, Any] = {
        "cores": settings["cores"],
        "processes": settings["cores"] // threads,
        "memory": settings["memory"],
        "walltime": settings["walltime"],
        "job_script_prologue": [f"export {NUMBA_THREADS_VARIABLE}={threads}"],
        "scheduler_options": {"dashboard_address": _on_host(dashboard_address, spec.host or LOOPBACK)},
    }
    if spec.host is not None:
        options["scheduler_options"]["host"] = spec.host
    if "queue" in settings:
        options["queue"] = settings["queue"]
    if "account" in settings:
        options["account"] = settings["account"]
    with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
        return SLURMCluster(**options)


@contextlib.contextmanager
def campaign_client(
    spec: ClusterSpec, runs: int, *, retries: int, dashboard_address: str | None = None
) -> Iterator[tuple[Any, str]]:
    """A connected ``distributed.Client`` for ``spec``, and a one-line description of it.

    The cluster is closed on exit (a remote scheduler is only disconnected from).

    Parameters
    ----------
    spec
        The campaign's ``cluster``.
    runs
        Runs to do: a local cluster never starts more workers than that.
    retries
        Worker deaths a run survives (local and SLURM; a remote scheduler has its own
        ``distributed.scheduler.allowed-failures``).
    dashboard_address
        Where a cluster started here serves its dashboard (default: port 8787 on
        ``spec.host``, or 127.0.0.1).
    """
    import dask
    from distributed import Client

    if spec.kind == "address":
        client = Client(spec.address, timeout="30s")
        try:
            yield client, f"scheduler {spec.address}"
        finally:
            client.close()
        return
    # For the cluster's whole life: the setting is read when a worker leaves (see KEEP_NANNIES).
    with dask.config.set(KEEP_NANNIES):
        if spec.kind == "slurm":
            cluster = slurm_cluster(spec, retries=retries, dashboard_address=dashboard_address)
            description = f"SLURM, {spec.slurm['jobs']} jobs of {spec.slurm['cores']} cores"
            cluster.scale(jobs=spec.slurm["jobs"])
        else:
            workers = default_workers(spec, runs)
            host = spec.host or LOOPBACK
            cluster = local_cluster(
                workers, spec.threads_per_worker, retries=retries, dashboard_address=_on_host(dashboard_address, host), host=host
            )
            description = f"local, {workers} workers x {spec.threads_per_worker} threads"
            if spec.workers is not None and spec.workers > workers and workers < runs:
                description += f" ({spec.workers} asked: capped by the {os.cpu_count()} cores)"
        try:
            client = Client(cluster)
            try:
                yield client, description
            finally:
                client.close()
        finally:
            cluster.close()


def _on_host(dashboard_address: str | None, host: str) -> str:
    """``dashboard_address``, bound to ``host`` when it names a port only (``":8787"``)."""
    if dashboard_address is None:
        return f"{host}:{DASHBOARD_PORT}"
    if dashboard_address.startswith(":"):
        return f"{host}{dashboard_address}"
    return dashboard_address
