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

A SLURM job that ends (``scancel``, its walltime, a node failure) takes its workers with it,
and no job is submitted in its place: :class:`JobWatch` tells the run loop when none of the
cluster's jobs is queued or running any more and no worker is left, so that the runs still
waiting end (``failed``, without a file: the next ``ekflow run`` runs them) instead of waiting
for a worker that cannot come. The job's end state (``CANCELLED``, ``TIMEOUT``) comes from
``squeue --states all``, which knows a job for ``MinJobAge`` seconds (300 by default) after it
ends.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import time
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
# The SLURM states in which a job may still bring workers (squeue --states all, %T), and the
# one a job shows while its processes are killed, before its final state (CANCELLED, TIMEOUT).
SLURM_LIVE_STATES = ("PENDING", "CONFIGURING", "RUNNING", "RESIZING", "SUSPENDED", "REQUEUED", "REQUEUE_HOLD", "REQUEUE_FED")
SLURM_ENDING = "COMPLETING"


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


def slurm_job_states(job_ids: list[str]) -> dict[str, str]:
    """Each of ``job_ids``' state (``RUNNING``, ``CANCELLED``, ``TIMEOUT``...) as ``squeue`` knows it.

    A job that ``squeue`` no longer knows is left out; when ``squeue`` cannot be run the result
    is empty.
    """
    if not job_ids:
        return {}
    try:
        listed = subprocess.run(
            ["squeue", "--noheader", "--states", "all", "--jobs", ",".join(job_ids), "--format", "%i %T"],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return {}
    states = {}
    for line in listed.stdout.splitlines():
        job, _, state = line.strip().partition(" ")
        if job in job_ids:
            states[job] = state.strip()
    return states


class JobWatch:
    """Whether a campaign's SLURM cluster can still bring a worker; see the module's text.

    Parameters
    ----------
    client
        The campaign's client; only a ``dask_jobqueue`` cluster started here
        (``client.cluster``) is watched, every other one always can.
    interval
        Seconds between two looks at ``squeue``, which happen only while no worker is there.
    """

    def __init__(self, client: Any, interval: float = 2.0) -> None:
        cluster = getattr(client, "cluster", None)
        self.cluster = cluster if hasattr(cluster, "job_cls") else None
        self.interval = interval
        self._last = -interval
        self._last_lost = -interval
        #: Runs lost with their worker's SLURM job, not yet recorded:
        #: ``(deadline, run, summary, job id)``; see :meth:`report_lost`.
        self.lost: list[tuple[float, Any, dict[str, Any], str]] = []

    def report_lost(self, on_end: Any) -> None:
        """Record each run of :attr:`lost` once its job is no longer ``COMPLETING``, or its deadline passed.

        Its reason then names the job and its state: ``worker lost while running it (SLURM job
        12 TIMEOUT): ...``; ``RUNNING`` when the job goes on and only the worker died.
        """
        now = time.monotonic()
        if not self.lost or now - self._last_lost < self.interval:
            return
        self._last_lost = now
        states = slurm_job_states(sorted({job for _, _, _, job in self.lost}))
        waiting = []
        for deadline, run, summary, job in self.lost:
            state = states.get(job, "ended")
            if state == SLURM_ENDING and now < deadline:
                waiting.append((deadline, run, summary, job))
                continue
            where = f"worker lost while running it (SLURM job {job} {state})"
            on_end(run, {**summary, "reason": summary.get("reason", "").replace("worker lost while running it", where, 1)})
        self.lost = waiting

    def ended(self) -> str | None:
        """``None`` while a worker is there or may come; else which jobs ended how (one line)."""
        if self.cluster is None or self.cluster.scheduler_info.get("workers"):
            return None
        now = time.monotonic()
        if now - self._last < self.interval:
            return None
        self._last = now
        jobs = list(self.cluster.workers.values())
        ids = [getattr(job, "job_id", None) for job in jobs]
        if not jobs or None in ids:  # still being submitted
            return None
        states = slurm_job_states(ids)
        if not states or any(state in SLURM_LIVE_STATES or state == SLURM_ENDING for state in states.values()):
            return None
        return ", ".join(f"SLURM job {job} {states.get(job, 'ended')}" for job in ids)
