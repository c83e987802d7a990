"""The dask clusters a campaign runs on: local processes, a remote scheduler, or SLURM jobs.

A worker's numba thread pool is sized when it is first launched, from ``NUMBA_NUM_THREADS``.
Local workers get the variable through the nanny's ``env`` (set in the worker process before
it starts working, and again at every restart) and pin numba to it before each run
(:func:`ekflow.campaigns.task.pin_numba_threads`); SLURM jobs export it in their job script.
Not through ``distributed.nanny.pre-spawn-environ``: the nanny writes those variables into its
own process's ``os.environ`` and never restores them, and with local workers that process is
the campaign's, whose own numba then refuses to compile ("Cannot set NUMBA_NUM_THREADS to a
different value once the threads have been launched").

Local workers are forked from one process that has imported the solver, xarray and dask once
(``multiprocessing``'s forkserver, :mod:`ekflow.campaigns.forkserver`), rather than each
importing them anew; ``ekflow run`` starts it before its own imports.

That process keeps the environment it starts with, and its workers keep its C library's
settings: started by a nanny, it would have dask's ``pre-spawn-environ``, and with it
``MALLOC_TRIM_THRESHOLD_`` (:data:`GLIBC_DEFAULTS`), which also fixes glibc's mmap threshold at
128 KiB, so that every
array above that size is mapped afresh and its pages faulted in one by one. A run did 67 to
80 times as many page faults in such a worker as in a plain process, and took 30-40 % more
CPU time (docs/performance.md, "Campaigns"); local workers keep glibc's own adaptive thresholds.

Nothing listens beyond this machine unless the campaign asks: a local cluster's scheduler,
workers and dashboard bind ``cluster.host``, 127.0.0.1 by default, and a SLURM cluster's
dashboard too. A SLURM scheduler must be reachable from the compute nodes, so it binds
``cluster.host`` when given and otherwise where ``dask_jobqueue`` puts it (the machine's
network interface).
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
from typing import Any, Iterator

from ekflow.campaigns.forkserver import start_forkserver
from ekflow.campaigns.schema import ClusterSpec, local_layout

NUMBA_THREADS_VARIABLE = "NUMBA_NUM_THREADS"
LOOPBACK = "127.0.0.1"
DASHBOARD_PORT = 8787
DEFAULT_DASHBOARD = f"{LOOPBACK}:{DASHBOARD_PORT}"
# dask's SpecCluster closes a worker's nanny for good when, lost-worker-timeout (15 s) after
# the worker left, no worker of its name is there: a worker restarted for a timeout and lost
# again (another timeout, a crash) just then would leave the cluster a worker short.
KEEP_NANNIES = {"distributed.deploy.lost-worker-timeout": "1000 days"}
#: Run in each local worker as it starts: Ctrl-C is the campaign's (see its ``dask_setup``).
WORKER_SETUP = "ekflow.campaigns.warmup"
FORKSERVER = {"distributed.worker.multiprocessing-method": "forkserver"}
#: Local workers' malloc as glibc sets it (a variable of the user's own environment still applies).
GLIBC_DEFAULTS = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
#: Local workers without dask's statistical profiler (it samples every thread's stack every
#: 10 ms, holding the GIL: the dashboard's Profile page stays empty) and with the event loop's
#: health check once a second rather than every 20 ms: both interrupt the run's thread. One
#: worker alone took 18 % longer for a Taylor–Green run with them (docs/performance.md, "A run
#: inside a worker"; no difference measured with two workers at once). The nannies' and
#: workers' memory checks run once a second instead of every 100 ms, and the system monitor
#: (the dashboard's System page) every 5 s instead of 0.5 s: an idle 2-worker cluster then
#: takes 0.16–0.24 s of CPU in 10 s in the campaign process and 0.05–0.09 s in each worker,
#: against 0.63–0.78 and 0.52–0.62 s (``python benchmarks/campaign_overhead.py --idle``), CPU
#: the runs get back on a small machine.
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}
# Seconds a closing worker has to stop before its nanny kills it (dask's default: 4 s, with a
# warning; a worker whose numba pool is busy finishing a cancelled run can take longer).
CLOSE_TIMEOUT = 30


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
    start_forkserver()
    # a nanny gives its worker the configuration set here (at every restart too)
    with dask.config.set({"distributed.scheduler.allowed-failures": retries, **FORKSERVER, **GLIBC_DEFAULTS, **QUIET_WORKERS}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            host=host,
            dashboard_address=_free_dashboard(_on_host(dashboard_address, host)),
            env={NUMBA_THREADS_VARIABLE: threads},
            preload=[WORKER_SETUP],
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
    # For the cluster's whole life: the settings are read when a worker leaves (see
    # KEEP_NANNIES) or is started again (FORKSERVER).
    with dask.config.set({**KEEP_NANNIES, **FORKSERVER}):
        if spec.kind == "slurm":
            cluster = slurm_cluster(spec, retries=retries, dashboard_address=dashboard_address)
            description = f"SLURM, {spec.slurm['jobs']} jobs of {spec.slurm['cores']} cores"
            cluster.scale(jobs=spec.slurm["jobs"])
        else:
            workers, threads = local_layout(spec, runs)
            host = spec.host or LOOPBACK
            cluster = local_cluster(workers, threads, retries=retries, dashboard_address=_on_host(dashboard_address, host), host=host)
            description = f"local, {workers} workers x {threads} threads"
            if spec.workers is not None and spec.workers > workers and workers < runs:
                description += f" ({spec.workers} asked: capped by the {os.cpu_count()} cores)"
        try:
            client = Client(cluster)
            try:
                yield client, description
            except BaseException:
                quiet_shutdown()
                raise
            finally:
                client.close()
        finally:
            _close(cluster)


class ClusterStart:
    """:func:`campaign_client` entered on a thread of its own, so that the campaign goes on meanwhile.

    Parameters
    ----------
    spec, runs, retries, dashboard_address
        As for :func:`campaign_client`.
    """

    def __init__(self, spec: ClusterSpec, runs: int, *, retries: int, dashboard_address: str | None = None) -> None:
        self._stack = contextlib.ExitStack()
        self._started: tuple[Any, str] | None = None
        self._error: BaseException | None = None
        arguments = (spec, runs)
        options = {"retries": retries, "dashboard_address": dashboard_address}
        self._thread = threading.Thread(target=self._start, args=(arguments, options), name="ekflow-cluster-start", daemon=True)
        self._thread.start()

    def _start(self, arguments: tuple[Any, ...], options: dict[str, Any]) -> None:
        try:
            self._started = self._stack.enter_context(campaign_client(*arguments, **options))
        except BaseException as error:  # noqa: BLE001 - handed over to the thread that waits
            self._error = error

    def result(self) -> tuple[Any, str]:
        """The client and its description, once started; what starting it raised, if it failed."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._started is not None
        return self._started

    def close(self) -> None:
        """Close the cluster (after its start ended, whichever way)."""
        self._thread.join()
        self._stack.close()


def quiet_shutdown() -> None:
    """Keep dask's own log quiet while a campaign stops early (Ctrl-C, an error).

    Its workers are stopped in the middle of a warm-up or a run, which dask logs as errors
    and warnings (a cancelled broadcast, a worker killed after 4 s); the campaign reports the
    interruption itself, in one line.
    """
    import logging

    # dask's configuration gives some of its loggers levels of their own (distributed.client:
    # warning), which a parent's level does not override
    names = [name for name in logging.root.manager.loggerDict if name.split(".")[0] == "distributed"]
    for name in ("distributed", "asyncio", "tornado", *names):  # asyncio: "Future exception was never retrieved"
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _free_dashboard(address: str) -> str:
    """``address``, or the same host with any free port when its port is taken (no warning)."""
    host, _, port = address.rpartition(":")
    if not port.isdigit() or int(port) == 0:
        return address
    with socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET) as probe:
        try:
            probe.bind((host.strip("[]") or LOOPBACK, int(port)))
        except OSError:
            return f"{host}:0"
    return address


def _close(cluster: Any) -> None:
    """Close ``cluster``, its workers given :data:`CLOSE_TIMEOUT` to stop."""
    try:
        cluster.close(timeout=CLOSE_TIMEOUT)
    except TypeError:  # a cluster class whose close takes no timeout
        cluster.close()


def _on_host(dashboard_address: str | None, host: str) -> str:
    """``dashboard_address``, bound to ``host`` when it names a port only (``":8787"``)."""
    if dashboard_address is None:
        return f"{host}:{DASHBOARD_PORT}"
    if dashboard_address.startswith(":"):
        return f"{host}{dashboard_address}"
    return dashboard_address
