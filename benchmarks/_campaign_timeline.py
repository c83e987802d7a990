"""Where a cold ``ekflow run`` spends its wall clock: a timeline of its processes (``benchmarks/campaign.py --timeline``).

Run as a script, ``python _campaign_timeline.py LOG run FILE ...`` is ``ekflow run FILE ...``
with timestamps (``time.time()``, process id, event) appended to ``LOG``: this file adds
itself to the forkserver's imports (:data:`ekflow.campaigns.forkserver.WORKER_PRELOAD`), where
it is imported last and so marks the moment the server can fork, and it wraps the functions
that begin and end each phase, in the campaign process and, through the forkserver, in every
worker. Nothing else changes: the command's own code runs as ``ekflow run`` runs it, and the
forkserver still starts before the campaign process's imports.

Events (:func:`phases` turns them into a table): the campaign process's imports and
validation done (``run_campaign`` entered), the local cluster's start and end, the warm-up
sent and done, the runs dispatched, ``campaign.nc`` written, the exit; the forkserver ready;
each worker's start, warm-up and every run's start and end.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

VARIABLE = "EKFLOW_BENCHMARK_TIMELINE"  # the log's path, for the forkserver and its workers
MODULE = Path(__file__).stem


def log(event: str) -> None:
    """Append ``event`` with the time and this process's id to the log named by :data:`VARIABLE`."""
    with open(os.environ[VARIABLE], "a") as stream:
        stream.write(f"{time.time():.4f} {os.getpid()} {event}\n")


def _wrapped(owner: Any, name: str, begin: str | None, end: str | None) -> None:
    """Replace ``owner.name`` by a function that logs ``begin`` before and ``end`` after it."""
    original: Callable[..., Any] = getattr(owner, name)

    def timed(*arguments: Any, **options: Any) -> Any:
        if begin:
            log(begin)
        try:
            return original(*arguments, **options)
        finally:
            if end:
                log(end)

    setattr(owner, name, timed)


def _in_workers() -> None:
    """Imported last by the forkserver: mark it ready, and time what its workers do."""
    import ekflow.campaigns.warmup as warmup
    import ekflow.scenes as scenes

    log("forkserver ready")
    _wrapped(warmup, "dask_setup", "worker started", None)
    _wrapped(warmup, "warm_up", "warm-up begins", "warm-up ends")
    original = scenes.run_scene

    def run_scene(*arguments: Any, **options: Any) -> Any:
        if sys._getframe(1).f_code.co_name == "warm_up":
            return original(*arguments, **options)  # a warm-up run: timed as the warm-up
        log("run begins")
        try:
            return original(*arguments, **options)
        finally:
            log("run ends")

    scenes.run_scene = run_scene


def _in_campaign_process() -> None:
    """Time the campaign process's phases (after the forkserver started: its imports go on meanwhile)."""
    import ekflow.campaigns as campaigns
    import ekflow.campaigns.clusters as clusters
    import ekflow.campaigns.execute as execute
    import ekflow.campaigns.warmup as warmup

    _wrapped(campaigns, "run_campaign", "campaign loaded", None)
    _wrapped(clusters, "local_cluster", "cluster starts", "cluster up")
    _wrapped(warmup, "prepare_workers", "warm-up sent", "warm-up done")
    _wrapped(execute, "dispatch", "runs dispatched", "last run recorded")
    _wrapped(execute, "_write_results_if_needed", None, "results written")


def run(arguments: list[str]) -> None:
    """``ekflow`` with ``arguments``, timed; exits as the console script does."""
    import ekflow.campaigns.forkserver as forkserver

    log("campaign process runs")
    forkserver.WORKER_PRELOAD = (*forkserver.WORKER_PRELOAD, MODULE)
    start = forkserver.start_forkserver

    def start_then_wrap() -> None:  # called again by the cluster's start: the server runs already
        start()
        forkserver.start_forkserver = start
        log("forkserver started")
        _in_campaign_process()

    forkserver.start_forkserver = start_then_wrap
    import ekflow.cli

    code = ekflow.cli.main(arguments)
    forkserver.stop_forkserver()
    log("exit")
    sys.stdout.flush()
    os._exit(code)


def phases(log_file: Path, started: float) -> tuple[dict[str, float], dict[str, float]]:
    """The timeline's moments (seconds after ``started``, the campaign process's start) and the workers' totals.

    Returns
    -------
    moments
        The first time of each campaign-process event and of the forkserver's; for the
        workers, the last worker's start and warm-up end, the first run's start and the last
        run's end.
    workers
        ``runs busy`` (summed run seconds over the workers), ``idle in run phase`` (summed
        seconds a worker was between runs or done while another still ran), ``workers``, and
        the most and the fewest runs one worker did.
    """
    events = [line.split(None, 2) for line in log_file.read_text().splitlines()]
    parsed = [(float(stamp) - started, int(pid), event) for stamp, pid, event in events]
    driver = next(pid for _, pid, event in parsed if event == "campaign process runs")
    moments: dict[str, float] = {}
    runs: dict[int, list[tuple[float, float]]] = {}
    begun: dict[int, float] = {}
    for seconds, pid, event in sorted(parsed):
        if pid == driver or event == "forkserver ready":
            moments.setdefault(event, seconds)
        elif event == "worker started":
            moments["last worker started"] = seconds
        elif event == "warm-up ends":
            moments["last warm-up ends"] = seconds
        elif event == "run begins":
            begun[pid] = seconds
        elif event == "run ends" and pid in begun:
            runs.setdefault(pid, []).append((begun.pop(pid), seconds))
    spans = [span for worker in runs.values() for span in worker]
    first, last = min(begin for begin, _ in spans), max(end for _, end in spans)
    moments["first run begins"], moments["last run ends"] = first, last
    busy = sum(end - begin for begin, end in spans)
    counts = [len(worker) for worker in runs.values()]
    return moments, {"runs busy": busy, "idle in run phase": len(runs) * (last - first) - busy, "workers": len(runs),
                     "most runs on a worker": max(counts), "fewest runs on a worker": min(counts)}


if __name__ == "__main__":
    os.environ[VARIABLE] = sys.argv[1]
    run(sys.argv[2:])
elif VARIABLE in os.environ and __name__ == MODULE:
    _in_workers()
