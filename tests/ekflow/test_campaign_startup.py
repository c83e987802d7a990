"""How ``ekflow run`` starts: a light first import, the forkserver first, numba started there once, quiet workers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import ekflow.campaigns as campaigns
from ekflow.campaigns.clusters import QUIET_WORKERS

REPOSITORY = Path(__file__).resolve().parents[2]
HEAVY = ("numba", "numpy", "scipy", "xarray", "distributed", "pyamg")


def _python(script: str, **environment: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", ""), **environment}
    return subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300, check=True).stdout


def test_the_command_and_the_forkserver_module_import_nothing_heavy() -> None:
    """What ``ekflow run`` imports before it starts the forkserver: the workers' imports then overlap its own."""
    printed = _python(
        "import sys, ekflow, ekflow.cli, ekflow.campaigns, ekflow.campaigns.forkserver; "
        f"print(sorted(set({HEAVY!r}) & set(sys.modules)))"
    )
    assert printed.strip() == "[]"


#: scipy modules only some runs need (surfaces, images, references), which ``ekflow run`` itself leaves out.
RUN_ONLY = ("scipy.spatial", "scipy.interpolate", "scipy.ndimage", "scipy.optimize")
#: What ``ekflow run`` needs only for ``campaign.nc``: imported on a thread of its own while the runs go.
END_ONLY = ("xarray", "pandas", "dask.array", "netCDF4")


@pytest.mark.parametrize("left_out", [RUN_ONLY, END_ONLY], ids=["run_only", "end_only"])
def test_the_campaign_process_starts_its_cluster_without_what_only_runs_or_its_end_need(left_out: tuple[str, ...]) -> None:
    """What ``ekflow run`` imports to parse, validate and start its cluster holds none of :data:`RUN_ONLY` and :data:`END_ONLY`.

    They are on its path to the first run (docs/performance.md, "Start-up").
    """
    printed = _python(
        "import sys, ekflow.cli, ekflow.campaigns.clusters, ekflow.campaigns.collect, ekflow.campaigns.execute; "
        "from ekflow.campaigns import load_campaign, run_campaign; from ekflow.scenes import SCENES; "
        f"ekflow.cli.build_parser(); load_campaign({str(REPOSITORY / 'campaigns' / 'quickstart.yaml')!r}); "
        f"print(sorted(set({left_out!r}) & set(sys.modules)))"
    )
    assert printed.strip() == "[]"


def test_the_campaign_process_imports_what_campaign_nc_needs_while_the_runs_go() -> None:
    """Once the workers are warm, a thread of the campaign process imports :data:`END_ONLY` (the end then waits for nothing)."""
    printed = _python(
        "import sys, ekflow.campaigns.execute as execute; "
        "thread = execute._load_writer_meanwhile(); thread.join(120); "
        f"print(thread.is_alive(), sorted(set({END_ONLY!r}) - set(sys.modules)))"
    )
    assert printed.strip() == "False []"


def test_the_packages_public_names_load_on_first_use() -> None:
    from ekflow.campaigns import execute, schema

    assert campaigns.run_campaign is execute.run_campaign and campaigns.load_campaign is schema.load_campaign
    assert set(campaigns.__all__) <= set(dir(campaigns))
    import ekflow
    from ekflow.campaigns import collect

    assert ekflow.open_campaign is collect.open_campaign
    for module, name in ((campaigns, "no_such_name"), (ekflow, "no_such_name")):
        try:
            getattr(module, name)
        except AttributeError as error:
            assert name in str(error)
        else:
            raise AssertionError(f"{module.__name__}.{name} should not exist")


START_PROBE = """
import importlib, sys
import numba.np.ufunc.parallel as parallel
from ekflow.campaigns.forkserver import WORKER_PRELOAD
for name in WORKER_PRELOAD:
    importlib.import_module(name)
from ekflow.campaigns.warmup import _module_kernels
from numba.core.registry import cpu_target
kernels = list(_module_kernels())
compiled = sum(len(kernel.overloads) for kernel in kernels)
print(len(kernels), compiled, len(cpu_target.target_context._registries), "numba.cpython.mathimpl" in sys.modules, parallel._is_initialized)
"""


def test_the_forkserver_starts_numba_without_a_kernel_or_a_thread_pool() -> None:
    """What the forkserver holds when it forks: numba's registries loaded, no kernel, no OpenMP (after which fork aborts)."""
    kernels, compiled, registries, lowering, initialized = _python(START_PROBE).split()
    assert int(kernels) > 0 and int(compiled) == 0  # each worker loads the kernels its runs call
    assert int(registries) > 0 and lowering == "True"  # what the first kernel a process loads would otherwise pay
    assert initialized == "False"


WARM_PROBE = """
import importlib, sys
from numba.core import dispatcher
from ekflow.campaigns.forkserver import WORKER_PRELOAD
# what a worker holds when the forkserver forks it: its imports and numba started, no kernel
for name in WORKER_PRELOAD:
    importlib.import_module(name)
from ekflow.campaigns import expand_runs, load_campaign
from ekflow.campaigns.warmup import code_path, warm_up, warmup_plan
from ekflow.scenes import SCENES, run_scene

looked_up = []  # kernels called with types they hold no machine code for: compiled or loaded now
original = dispatcher.Dispatcher._compile_for_args
def counted(self, *arguments, **options):
    looked_up.append(self.py_func.__qualname__)
    return original(self, *arguments, **options)
dispatcher.Dispatcher._compile_for_args = counted

runs = expand_runs(load_campaign(sys.argv[1]))
warm_up(warmup_plan(runs))
warmed = len(looked_up)
looked_up.clear()
paths = {}
for run in runs:  # the first run of each code path
    paths.setdefault(code_path(*SCENES[run.scene].warmup_run(run.parameters)), run)
for run in paths.values():
    run_scene(run.scene, {**run.parameters, **({"t_end": 0.02} if run.scene == "ek_corners" else {})})
print(warmed, len(paths), sorted(set(looked_up)))
"""
SMALL_CAMPAIGNS = {
    "electrode": "scene: random_electrode\nparameters: {size: 16, grain_radius: 0.1}\nsweep:\n  grid:\n    zeta: [-1, 0]\n",
    "double_layer": "scene: gouy_chapman\nsweep:\n  grid:\n    nx: [100, 200]\n",
    # 2 304 rows: a multigrid hierarchy with smoothed levels, which no warm-up run reaches
    "taylor_green": "scene: taylor_green\nparameters: {nx: 48, t_end: 0.02}\nsweep:\n  grid:\n    Re: [10, 100]\n",
}


@pytest.mark.parametrize("campaign", ["quickstart", *SMALL_CAMPAIGNS])
def test_after_the_warm_up_a_campaigns_runs_compile_and_load_nothing(campaign: str, tmp_path: Path) -> None:
    """The warm-up's promise: numba's compilation and cache loading are in no run's ``wall_time``.

    In a process that imported what the forkserver gives a worker (no kernel: the warm-up
    alone must reach every one), and warmed up for the campaign, the first run of each code
    path at its own size calls no kernel for types it has no machine code for (``Dispatcher._compile_for_args``,
    numba's path to the compiler and the cache): the quickstart's four (cut to t_end 0.02), a
    generated electrode of 16 voxels warmed up on one of 8, charged and not (steady solves), a
    double layer at nx 100 and 200 warmed up at nx 16, and Taylor–Green at nx 48, whose
    multigrid smooths (the warm-up's runs, below 500 rows, do not).
    """
    if campaign == "quickstart":
        path = REPOSITORY / "campaigns" / "quickstart.yaml"
    else:
        path = tmp_path / f"{campaign}.yaml"
        path.write_text(f"name: {campaign}\n{SMALL_CAMPAIGNS[campaign]}output: {tmp_path / 'out'}\n")
    env = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", ""), "NUMBA_NUM_THREADS": "1"}
    printed = subprocess.run([sys.executable, "-c", WARM_PROBE, str(path)], env=env, capture_output=True, text=True,
                             timeout=300, check=True).stdout
    warmed, paths, looked_up = printed.split(maxsplit=2)
    assert int(warmed) > 0  # the warm-up loads the kernels its runs call
    assert int(paths) == {"quickstart": 4, "electrode": 2, "double_layer": 1, "taylor_green": 1}[campaign]
    assert looked_up.strip() == "[]"


def test_a_worker_comes_from_the_forkserver_with_dask_quiet(client) -> None:
    def probe() -> dict:
        import dask

        return {name: dask.config.get(name) for name in QUIET_WORKERS}

    for settings in client.run(probe).values():
        assert settings == QUIET_WORKERS


def test_a_workers_lost_heartbeat_at_shutdown_prints_nothing_and_its_other_errors_still_do(client) -> None:
    """A heartbeat that meets the closing scheduler is not a traceback on the campaign's stderr."""

    def probe() -> tuple[bool, bool]:
        import logging

        worker_log = logging.getLogger("distributed.worker")

        def passes(message: str) -> bool:
            record = worker_log.makeRecord("distributed.worker", logging.ERROR, __file__, 0, message, (), None)
            return all(rule(record) if callable(rule) else rule.filter(record) for rule in worker_log.filters)

        return passes("Failed to communicate with scheduler during heartbeat."), passes("Unexpected exception during heartbeat. Closing worker.")

    for lost, unexpected in client.run(probe).values():
        assert not lost and unexpected


STOP_PROBE = """
import os, time
from multiprocessing import forkserver
from ekflow.campaigns.forkserver import start_forkserver, stop_forkserver
start_forkserver()
start_forkserver()  # once only
pid = forkserver._forkserver._forkserver_pid
stop_forkserver()  # in the middle of its imports
try:
    os.kill(pid, 0)
    print("alive")
except ProcessLookupError:
    print("gone")
stop_forkserver()  # none left: nothing to do
"""


def test_the_forkserver_stops_at_once_even_in_the_middle_of_its_imports() -> None:
    assert _python(STOP_PROBE).strip() == "gone"


SIGINT_PROBE = """
import signal
from multiprocessing import forkserver
from ekflow.campaigns.forkserver import start_forkserver, stop_forkserver
start_forkserver()
pid = forkserver._forkserver._forkserver_pid
status = open(f"/proc/{pid}/status").read()
blocked, ignored = (int(status.split(name)[1].split()[0], 16) for name in ("SigBlk:", "SigIgn:"))
here = signal.pthread_sigmask(signal.SIG_BLOCK, set())
print(bool((blocked | ignored) & (1 << (signal.SIGINT - 1))), signal.SIGINT not in here and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
stop_forkserver()
"""


def test_the_forkserver_ignores_ctrl_c_from_its_start_and_the_campaign_keeps_its_own_handler() -> None:
    """Ctrl-C reaches the process group while the server still imports: a KeyboardInterrupt there would print a traceback."""
    assert _python(SIGINT_PROBE).split() == ["True", "True"]
