"""Benchmark of the campaign driver's own cost per run, at 10², 10³ and 10⁴ runs.

    python benchmarks/campaign_overhead.py                    # 100, 1000, 10000 runs
    python benchmarks/campaign_overhead.py --runs 100 1000    # a quicker look
    python benchmarks/campaign_overhead.py --parsing          # the hostile YAML files instead
    python benchmarks/campaign_overhead.py --run-file         # a tiny run's file and dataset
    python benchmarks/campaign_overhead.py --idle             # an idle local cluster's CPU

How the driver's cost is isolated: each campaign (``taylor_green``, ``Re`` swept over N
values) runs through :func:`ekflow.campaigns.run_campaign` on an in-process dask cluster (one
worker thread) with a trivial task in place of the scene: it writes a 64-byte run file and
returns a summary of the usual shape (ten diagnostics, sha256, size). The driver's code is
timed around its three parts, on its own thread:

- ``submit``: creating the N futures (in :mod:`ekflow.campaigns.dispatch`);
- ``record``: each run's end (entry, journal line with fsync, progress line), summed;
- ``final``: writing ``campaign.nc`` and ``manifest.json`` once at the end.

"driver ms/run" is their sum over N; the goal is <= 20 ms and flat in N. "wall ms/run" is the
whole invocation over N, dask's scheduling and the trivial tasks included (they share the
process). "rerun ms/run" is a second ``run_campaign`` on the finished folder, which checks
every run file's sha256 and computes nothing. "rewrite ms" is one whole write of
``campaign.nc`` and the manifest at N runs: what every run cost when they were rewritten after
each one.

``--run-file``: what a tiny run costs outside its ``wall_time`` (a Taylor–Green nx 16 run,
25 variables): building its dataset (:func:`ekflow.scenes.dataset.scene_dataset`), and writing
its file through :func:`ekflow.netcdf_direct.write_netcdf4` against xarray's ``to_netcdf``, each
without the ``fsync``, then the whole atomic write (:func:`ekflow.storage.write_netcdf_atomically`,
with it); the numbers written through netCDF4's ``[...]`` instead of ``Variable._put``
(``netcdf_direct.RAW_PUT`` off); and the BLAS thread limit every run sets, through
threadpoolctl's ``threadpool_limits`` (which looks for the thread pools at each call) against
the controller ``run_scene`` keeps (:func:`ekflow.scenes.scene._blas_threads`); interleaved,
medians of 60.

``--idle``: the CPU time an idle 2-worker local cluster takes in 10 s (psutil), in this process
(scheduler, nannies, client) and in each worker, with the monitors of
:data:`ekflow.campaigns.clusters.QUIET_WORKERS` and with dask's own defaults, one after the
other, twice.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPOSITORY = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPOSITORY))

import ekflow.campaigns.dispatch as dispatch_module  # noqa: E402
import ekflow.campaigns.execute as execute_module  # noqa: E402
from ekflow.campaigns import expand_runs, load_campaign, run_campaign  # noqa: E402

DIAGNOSTICS = ("wall_time", "n_steps", "n_particles", "dt", "t_final", "speed_l1_error", "velocity_l2_error",
               "max_speed", "helmholtz_iterations", "poisson_iterations")


def trivial_task(
    scene: str, parameters: dict[str, Any], run_file: str, relative_path: str, command: str, output: Any = None
) -> dict[str, Any]:
    """A run that costs nothing: a 64-byte file written here (``output_mode`` shared) and a summary shaped like a real one."""
    data = hashlib.sha256(run_file.encode()).hexdigest().encode()
    Path(run_file).parent.mkdir(parents=True, exist_ok=True)
    Path(run_file).write_bytes(data)
    diagnostics = {name: float(index) for index, name in enumerate(DIAGNOSTICS)}
    return {
        "status": "ok", "reason": "", "failed_step": None, "wall_time": 0.0, "path": relative_path,
        "diagnostics": diagnostics, "variables": {name: {"units": "1", "long_name": name} for name in DIAGNOSTICS},
        "file_written": True, "sha256": hashlib.sha256(data).hexdigest(), "size": len(data),
    }


class Timer:
    """Sums the seconds spent inside the functions it wraps, per label."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, label: str, function: Any) -> Any:
        def timed(*arguments: Any, **options: Any) -> Any:
            start = time.perf_counter()
            try:
                return function(*arguments, **options)
            finally:
                self.seconds[label] = self.seconds.get(label, 0.0) + time.perf_counter() - start

        return timed


def measure(runs: int, client: Any, folder: Path) -> dict[str, float]:
    path = folder / f"c{runs}.yaml"
    values = ", ".join(f"{1.0 + index * 1e-3:.4f}" for index in range(runs))
    path.write_text(f"name: c{runs}\nscene: taylor_green\nparameters: {{nx: 8}}\nsweep: {{grid: {{Re: [{values}]}}}}\n"
                    f"output: {folder / f'c{runs}'}\n")
    start = time.perf_counter()
    campaign = load_campaign(path)
    expand_runs(campaign)
    load_seconds = time.perf_counter() - start

    timer = Timer()
    original_dispatch, original_write = dispatch_module.dispatch, execute_module.write_results

    def timed_dispatch(client_, campaign_, layout, todo, on_end, *rest: Any, **options: Any) -> None:
        submit = client_.submit

        class Timed:  # the client with its submit timed, the rest as it is
            def __getattr__(self, name: str) -> Any:
                return timer.wrap("submit", submit) if name == "submit" else getattr(client_, name)

        original_dispatch(Timed(), campaign_, layout, todo, timer.wrap("record", on_end), *rest, **options)

    execute_module.dispatch = timed_dispatch
    execute_module.write_results = timer.wrap("final", original_write)
    try:
        start = time.perf_counter()
        outcome = run_campaign(campaign, client=client, stream=io.StringIO(), task=trivial_task)
        wall = time.perf_counter() - start
    finally:
        execute_module.dispatch, execute_module.write_results = original_dispatch, original_write
    assert len(outcome.computed) == runs and outcome.exit_code() == 0
    start = time.perf_counter()
    again = run_campaign(campaign, client=client, stream=io.StringIO(), task=trivial_task)
    rerun = time.perf_counter() - start
    assert again.computed == [] and len(again.skipped) == runs
    driver = sum(timer.seconds.get(label, 0.0) for label in ("submit", "record", "final"))
    return {
        "runs": runs, "load": load_seconds, "submit": timer.seconds.get("submit", 0.0), "record": timer.seconds["record"],
        "final": timer.seconds["final"], "driver": driver, "wall": wall, "rerun": rerun,
    }


def overhead(counts: list[int]) -> None:
    from distributed import Client, LocalCluster

    print(f"campaign driver overhead, trivial runs, in-process dask (1 thread); {os.cpu_count()} cores")
    header = f"{'runs':>7} {'load s':>8} {'submit ms/run':>14} {'record ms/run':>14} {'final s':>8} " \
             f"{'driver ms/run':>14} {'wall ms/run':>12} {'rerun ms/run':>13} {'rewrite ms':>11}"
    print(header)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0") as cluster:
        with Client(cluster) as client, tempfile.TemporaryDirectory() as folder:
            for runs in counts:
                row = measure(runs, client, Path(folder))
                print(f"{runs:>7} {row['load']:>8.2f} {1e3 * row['submit'] / runs:>14.3f} {1e3 * row['record'] / runs:>14.3f} "
                      f"{row['final']:>8.2f} {1e3 * row['driver'] / runs:>14.3f} {1e3 * row['wall'] / runs:>12.3f} "
                      f"{1e3 * row['rerun'] / runs:>13.3f} {1e3 * row['final']:>11.0f}", flush=True)


def parsing() -> None:
    """The three hostile files of tests/ekflow/test_campaign_limits.py: seconds and peak MB.

    The seconds are those of ``main(["validate", FILE])`` alone; the peak is the whole
    process's resident memory, the imports of numpy, numba, xarray and dask included.
    """
    import subprocess

    sys.path.insert(0, str(REPOSITORY / "tests" / "ekflow"))
    from test_campaign_limits import alias_bomb, big_list, deep_nesting

    print(f"{'file':<14} {'bytes':>10} {'exit':>5} {'seconds':>8} {'peak RSS MB':>12}")
    with tempfile.TemporaryDirectory() as folder:
        for name, maker in (("alias bomb", alias_bomb), ("500 levels", deep_nesting), ("39 MB list", big_list)):
            path = Path(folder) / "hostile.yaml"
            path.write_text(maker())
            # VmHWM, not ru_maxrss: the latter keeps the parent's peak across fork and exec
            script = ("import re, sys, time; from ekflow.cli import main; start = time.perf_counter(); "
                      f"code = main(['validate', {str(path)!r}]); elapsed = time.perf_counter() - start; "
                      "peak = int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1)); "
                      "print(code, elapsed, peak / 1024)")
            result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPOSITORY)
            code, seconds, peak = result.stdout.split()
            print(f"{name:<14} {path.stat().st_size:>10} {code:>5} {float(seconds):>8.2f} {float(peak):>12.0f}")


def run_file_costs(repeats: int = 60) -> None:
    import statistics

    from ekflow.netcdf_direct import write_netcdf4
    from ekflow.scenes import SCENES
    from ekflow.scenes.dataset import scene_dataset
    from ekflow.storage import coordinates_without_fill, write_netcdf_atomically

    scene = SCENES["taylor_green"]
    parameters = scene.resolve({"nx": 16, "t_end": 0.1})
    result = scene.run(dict(parameters))
    dataset = scene_dataset(scene, parameters, result, 0.0)
    encoding = coordinates_without_fill(dataset)
    with tempfile.TemporaryDirectory(prefix="ekflow-run-file-") as folder:
        ways = {
            "dataset (scene_dataset)": lambda index: scene_dataset(scene, parameters, result, 0.0),
            "netcdf_direct.write_netcdf4": lambda index: write_netcdf4(dataset, Path(folder) / f"d{index}.nc", encoding),
            "xarray to_netcdf": lambda index: dataset.to_netcdf(Path(folder) / f"x{index}.nc", engine="netcdf4", encoding=encoding),
            "write_netcdf_atomically (fsync)": lambda index: write_netcdf_atomically(dataset, Path(folder) / f"a{index}.nc"),
            "write_netcdf4, numbers through [...]": lambda index: _without_raw_put(write_netcdf4, dataset, Path(folder) / f"b{index}.nc", encoding),
            "BLAS limit, threadpool_limits": lambda index: _blas_limit_searched(),
            "BLAS limit, kept controller": lambda index: _blas_limit_kept(),
        }
        times: dict[str, list[float]] = {name: [] for name in ways}
        for index in range(repeats + 3):
            for name, way in ways.items():
                start = time.perf_counter()
                way(index)
                if index >= 3:
                    times[name].append(time.perf_counter() - start)
    print(f"a taylor_green nx 16 run file ({len(dataset.variables)} variables), medians of {repeats}, "
          f"load {os.getloadavg()[0]:.1f}:")
    for name, values in times.items():
        print(f"  {name:<34}{statistics.median(values) * 1e3:8.1f} ms")
    ratio = statistics.median(times["xarray to_netcdf"]) / statistics.median(times["netcdf_direct.write_netcdf4"])
    print(f"  to_netcdf / write_netcdf4          {ratio:8.2f}")


def _without_raw_put(write: Any, *arguments: Any) -> None:
    import ekflow.netcdf_direct as netcdf_direct

    netcdf_direct.RAW_PUT = False
    try:
        write(*arguments)
    finally:
        netcdf_direct.RAW_PUT = True


def _blas_limit_searched() -> None:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        pass


def _blas_limit_kept() -> None:
    from ekflow.scenes.scene import _blas_threads

    with _blas_threads().limit(limits=1, user_api="blas"):
        pass


IDLE = """
import json, sys, time
import psutil
sys.path.insert(0, sys.argv[1])
from ekflow.campaigns import clusters

if __name__ == "__main__":
    if sys.argv[2] == "dask":
        clusters.QUIET_WORKERS.clear()
    from distributed import Client
    cluster = clusters.local_cluster(2, 1, retries=0, dashboard_address=":0")
    with Client(cluster) as client:
        client.wait_for_workers(2)
        time.sleep(2.0)  # the workers' start-up done
        me = psutil.Process()
        workers = [psutil.Process(pid) for pid in client.run(lambda: __import__("os").getpid()).values()]
        before = [process.cpu_times() for process in [me, *workers]]
        time.sleep(10.0)
        after = [process.cpu_times() for process in [me, *workers]]
        print(json.dumps([a.user + a.system - b.user - b.system for a, b in zip(after, before)]))
    cluster.close()
"""


def idle_cluster(repeats: int = 2) -> None:
    import json
    import subprocess

    measured: dict[str, list[list[float]]] = {"QUIET_WORKERS": [], "dask's defaults": []}
    for _ in range(repeats):
        for name, mode in (("QUIET_WORKERS", "quiet"), ("dask's defaults", "dask")):
            done = subprocess.run([sys.executable, "-c", IDLE, str(REPOSITORY), mode], capture_output=True, text=True, check=True)
            measured[name].append(json.loads(done.stdout.splitlines()[-1]))
    print(f"an idle 2-worker local cluster, CPU seconds in 10 s (psutil), load {os.getloadavg()[0]:.1f}:")
    for name, rows in measured.items():
        for row in rows:
            print(f"  {name:<18} campaign process {row[0]:.2f} s, workers " + ", ".join(f"{value:.2f} s" for value in row[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--parsing", action="store_true", help="time the hostile YAML files instead")
    parser.add_argument("--run-file", action="store_true", help="time a tiny run's dataset and file instead")
    parser.add_argument("--idle", action="store_true", help="an idle local cluster's CPU instead")
    arguments = parser.parse_args()
    if arguments.idle:
        idle_cluster()
    elif arguments.run_file:
        run_file_costs()
    elif arguments.parsing:
        parsing()
    else:
        overhead(arguments.runs)


if __name__ == "__main__":
    main()
