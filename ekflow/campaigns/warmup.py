"""Workers ready to run before the first run arrives: imports done, kernels compiled or loaded.

numba compiles a kernel in the process that first calls it and keeps the machine code in its
cache (``cache=True``, :mod:`solver._jit`); a later process loads it from there instead, which
still takes its time on the first call. Both would otherwise land in the first runs'
``wall_time``, and on a fresh install every worker would compile the same kernels at once,
each slowed by the others.

Before the first run, the campaign process therefore sends each worker a few tiny runs
(:meth:`ekflow.scenes.scene.Scene.warmup_run`), one per distinct code path of the
campaign (:func:`warmup_plan`), as a worker plugin (:class:`WarmUp`) so that a worker
restarted later (a run's timeout) warms up again before it takes a run. When most of the
solver's kernels have nothing in numba's cache (:func:`cache_is_cold`), one worker compiles
first, announced in one line, and the others then load what it cached.
"""

from __future__ import annotations

import asyncio
import sys
import time
import uuid
from typing import Any, Iterator, Mapping, Sequence, TextIO

from distributed.diagnostics.plugin import WorkerPlugin

from ekflow.campaigns.expand import Run

#: At most this many distinct warm-up runs per campaign.
MAX_WARMUPS = 6
PLUGIN_NAME = "ekflow-warm-up"


def code_path(scene: str, parameters: Mapping[str, Any]) -> tuple[Any, ...]:
    """What decides which kernels a run calls: its scene, its non-float values, its floats' signs.

    Two runs that differ only in a float's magnitude (``Re``, ``dt``) call the same kernels;
    a zero (an uncharged wall: no Poisson–Boltzmann solve) or a sign may take another branch.
    """
    items = []
    for name, value in sorted(parameters.items()):
        if isinstance(value, float):
            value = ("float", (value > 0) - (value < 0))
        items.append((name, value))
    return (scene, tuple(items))


def warmup_plan(runs: Sequence[Run], limit: int = MAX_WARMUPS) -> list[tuple[str, dict[str, Any]]]:
    """The tiny runs that call the kernels of ``runs``: one per code path, at most ``limit``.

    Parameters
    ----------
    runs
        The runs about to be done, in campaign order.
    limit
        The most warm-up runs (the first code paths met).

    Returns
    -------
    list of (scene, overrides)
        For :func:`warm_up`; empty when the scene gives no warm-up.
    """
    from ekflow.scenes import SCENES

    plan: dict[tuple[Any, ...], tuple[str, dict[str, Any]]] = {}
    for run in runs:
        warm = SCENES[run.scene].warmup_run(run.parameters)
        if warm is None:
            continue
        path = code_path(*warm)
        if path not in plan:
            plan[path] = warm
            if len(plan) == limit:
                break
    return list(plan.values())


def warm_up(plan: Sequence[tuple[str, Mapping[str, Any]]]) -> dict[str, Any]:
    """Run every tiny run of ``plan`` here, and pin numba's threads; called on a worker.

    A warm-up run that fails is not an error: the kernels it reached are compiled, and a real
    run reports its own failure. The multigrid sweeps, which runs too small for a second
    level never call, are given their machine code too (:func:`solver.linalg.load_sweeps`).

    Returns
    -------
    dict
        ``seconds`` the warm-up took, ``runs`` done.
    """
    from ekflow.campaigns.task import pin_numba_threads
    from ekflow.scenes import run_scene
    from ekflow.storage import write_netcdf_atomically  # noqa: F401 - a run's imports, done here
    from solver.linalg import load_sweeps

    start = time.perf_counter()
    pin_numba_threads()
    for scene, overrides in plan:
        try:
            run_scene(scene, dict(overrides))
        except Exception:  # noqa: BLE001 - bad warm-up parameters only skip the warm-up
            continue
    load_sweeps()
    return {"seconds": time.perf_counter() - start, "runs": len(plan)}


class WarmUp(WorkerPlugin):
    """A worker plugin running :func:`warm_up` on every worker as it joins.

    The scheduler sends a worker no task before its plugins are set up; the warm-up runs on
    a thread of its own, so that the worker's event loop keeps answering meanwhile.

    Parameters
    ----------
    plan
        :func:`warmup_plan` of the campaign.
    """

    name = PLUGIN_NAME
    idempotent = False

    def __init__(self, plan: Sequence[tuple[str, Mapping[str, Any]]]) -> None:
        self.plan = [(scene, dict(overrides)) for scene, overrides in plan]

    async def setup(self, worker: Any) -> None:
        """Warm ``worker``'s process up; a worker closed meanwhile (Ctrl-C) just stops waiting."""
        try:
            await asyncio.get_running_loop().run_in_executor(None, warm_up, self.plan)
        except asyncio.CancelledError:
            return


def _module_kernels() -> Iterator[Any]:
    """The numba kernels defined at the top level of the solver's and ekflow's modules imported so far."""
    from numba.core.dispatcher import Dispatcher

    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(("solver", "ekflow")):
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher) and value.__module__ == name:
                yield value


def cache_is_cold() -> bool:
    """Whether fewer than half of the solver's kernels have code in numba's cache.

    Looks at the index file numba keeps next to each kernel's cache (for this numba and the
    kernel's source as it is now) without compiling anything; only the kernels of modules
    imported so far are counted (a campaign has imported its scene's).
    """
    kernels = cached = 0
    for kernel in _module_kernels():
        kernels += 1
        try:
            cached += bool(kernel._cache._cache_file._load_index())  # numba's own lookup
        except Exception:  # noqa: BLE001 - an uncached or unreadable kernel
            continue
    return kernels > 0 and 2 * cached < kernels


def start_numba() -> None:
    """numba's own start-up, which the first kernel a process loads or compiles would pay: its typing and lowering registries.

    Loads no kernel and starts no thread pool (a ``parallel`` kernel's OpenMP, after which a
    process must not fork); the forkserver does this (:mod:`ekflow.campaigns.worker_numba`).
    """
    from numba.core.registry import cpu_target

    cpu_target.target_context.refresh()
    cpu_target.typing_context.refresh()


def prepare_workers(client: Any, plan: Sequence[tuple[str, Mapping[str, Any]]], stream: TextIO | None = None) -> bool:
    """Warm up every worker of ``client`` before any run is sent, compiling only once.

    Parameters
    ----------
    client
        A connected ``distributed.Client``.
    plan
        :func:`warmup_plan` of the runs to do; nothing is done when empty.
    stream
        Where the compilation is announced (default stdout).

    Returns
    -------
    bool
        Whether the warm-up plugin was registered (:func:`forget_workers` takes it off again).
    """
    if not plan:
        return False
    stream = stream or sys.stdout
    if cache_is_cold():
        workers = sorted(client.scheduler_info(n_workers=-1).get("workers", {}))
        print(
            "compiling the solver's kernels once, in one worker (numba's cache is empty: a fresh "
            "install or a new solver); the other workers then load them",
            file=stream,
            flush=True,
        )
        start = time.perf_counter()
        client.submit(warm_up, list(plan), workers=workers[:1] or None, pure=False, key=f"ekflow-compile-{uuid.uuid4().hex[:8]}").result()
        print(f"compiled in {time.perf_counter() - start:.1f} s", file=stream, flush=True)
    client.register_plugin(WarmUp(plan), name=PLUGIN_NAME)
    return True


def dask_setup(worker: Any) -> None:
    """A local worker's preload (:func:`ekflow.campaigns.clusters.local_cluster`): numba's threads, Ctrl-C.

    A Ctrl-C on a terminal reaches every process of its group, the workers too, which would
    each print a traceback; the campaign process stops them itself. What dask logs in a
    worker below an error (a run cancelled by that stop, for one) is not shown either: a
    run's problems are in its summary, a lost worker in the campaign's.
    """
    import logging
    import signal
    import threading

    from ekflow.campaigns.task import pin_numba_threads

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    logging.getLogger("distributed.worker").addFilter(quiet_lost_heartbeat)
    # numba was imported by the forkserver, before the nanny set NUMBA_NUM_THREADS here
    pin_numba_threads()


def quiet_lost_heartbeat(record: Any) -> bool:
    """A logging filter: drop a worker's "Failed to communicate with scheduler during heartbeat." and its traceback.

    A heartbeat in flight while the campaign closes its cluster meets a closed scheduler, and
    the worker logs that with a traceback on the campaign's stderr (15 lines, seen once in the
    runs of ``python benchmarks/campaign.py --nx 96 --repeat 2``). The worker goes on either way; a scheduler lost during a campaign is the campaign
    process's to report ("the scheduler was lost", :mod:`ekflow.campaigns.dispatch`).
    """
    return not str(record.msg).startswith("Failed to communicate with scheduler during heartbeat")


def forget_workers(client: Any) -> None:
    """Take the warm-up plugin that :func:`prepare_workers` registered off ``client``'s cluster (a shared scheduler keeps no trace).

    Only for a plugin that was registered: the scheduler logs an error with a traceback for
    one it does not have.
    """
    try:
        client.unregister_worker_plugin(PLUGIN_NAME)
    except Exception:  # noqa: BLE001 - the cluster is gone
        pass
