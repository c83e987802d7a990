"""Benchmark of the campaign service.

    python benchmarks/campaign.py                 # 8 runs of taylor_green nx 64, t_end 1, on 2 workers
    python benchmarks/campaign.py --nx 48 --runs 4 --workers 2

1. Parallel speed-up: the same equal runs (taylor_green, implicit2, Re 100 + i, so each has
   its own key and the same cost) (a) one after another in this process (run_scene and the
   atomic write, as a worker does), (b) as a campaign that starts its own local cluster
   (``ekflow run`` end to end: cluster start, worker imports, runs, manifest, campaign.nc),
   (c) as a campaign on an already started, warmed cluster. Goal: (a)/(b) >= 1.8 on 2 workers.
2. Rerun overhead: ``ekflow run`` on the finished campaign, as a fresh process, start to exit.
   Goal: under 2 s, and no run computed again (every run file keeps its inode).

The machine may be shared: the table says what was measured, with the number of cores.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPOSITORY))

from ekflow.campaigns import expand_runs, load_campaign, run_campaign  # noqa: E402
from ekflow.campaigns.clusters import local_cluster  # noqa: E402
from ekflow.scenes import run_scene  # noqa: E402
from ekflow.storage import write_netcdf_atomically  # noqa: E402

CAMPAIGN = """\
name: {name}
scene: taylor_green
parameters: {{nx: {nx}, t_end: {t_end}, scheme: implicit2}}
sweep:
  grid:
    Re: [{reynolds}]
cluster: {{workers: {workers}, threads_per_worker: 1}}
output: {output}
"""


def write_campaign(folder: Path, name: str, arguments: argparse.Namespace) -> Path:
    """A campaign file of ``arguments.runs`` equal runs writing into ``folder/name``."""
    reynolds = ", ".join(str(100 + index) for index in range(arguments.runs))
    path = folder / f"{name}.yaml"
    path.write_text(
        CAMPAIGN.format(
            name=name, nx=arguments.nx, t_end=arguments.t_end, reynolds=reynolds, workers=arguments.workers, output=folder / name
        )
    )
    return path


def serial(path: Path, folder: Path, threads: int | None = None) -> float:
    """Seconds to run every run of the campaign one after another in this process.

    ``threads``: numba's threads for the solver's parallel loops (default: all cores, as
    numba starts); a campaign worker has ``threads_per_worker`` of them.
    """
    import numba

    campaign = load_campaign(path)
    default = numba.get_num_threads()
    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    try:
        run_scene("taylor_green", {"nx": 8, "t_end": 0.01})  # numba's compilation is not the runs' cost
        start = time.perf_counter()
        for run in expand_runs(campaign):
            dataset, _ = run_scene(run.scene, run.parameters)
            write_netcdf_atomically(dataset, folder / "serial" / f"{run.key}.nc")
        return time.perf_counter() - start
    finally:
        numba.set_num_threads(default)


def _warm() -> None:
    from ekflow.scenes import run_scene as warm_run

    warm_run("taylor_green", {"nx": 8, "t_end": 0.01})


def campaign_warm(path: Path, workers: int) -> float:
    """Seconds for the campaign on a cluster started and warmed beforehand."""
    from distributed import Client

    cluster = local_cluster(workers, 1, retries=1, dashboard_address=":0")
    try:
        with Client(cluster) as client:
            client.run(_warm)
            start = time.perf_counter()
            outcome = run_campaign(load_campaign(path), client=client, stream=io.StringIO())
            elapsed = time.perf_counter() - start
    finally:
        cluster.close()
    assert outcome.exit_code() == 0, outcome.statuses()
    return elapsed


def ekflow_run(path: Path) -> tuple[float, str]:
    """Seconds of ``ekflow run FILE`` as a fresh process, and what it printed."""
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    start = time.perf_counter()
    finished = subprocess.run(
        [sys.executable, "-m", "ekflow.cli", "run", str(path)], env=environment, capture_output=True, text=True
    )
    elapsed = time.perf_counter() - start
    if finished.returncode != 0:
        raise SystemExit(f"ekflow run failed ({finished.returncode}): {finished.stderr.strip()}")
    return elapsed, finished.stdout


def inodes(folder: Path) -> dict[str, int]:
    return {path.name: path.stat().st_ino for path in (folder / "runs").glob("*.nc")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=8, help="equal runs (default 8)")
    parser.add_argument("--nx", type=int, default=64, help="taylor_green resolution (default 64)")
    parser.add_argument("--t-end", type=float, default=1.0, help="taylor_green final time (default 1)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ekflow-campaign-benchmark-") as temporary:
        folder = Path(temporary)
        cold = write_campaign(folder, "cold", arguments)
        warm = write_campaign(folder, "warm", arguments)
        one_by_one = serial(cold, folder)
        one_thread = serial(cold, folder, threads=1)
        end_to_end, _ = ekflow_run(cold)
        on_warm_cluster = campaign_warm(warm, arguments.workers)
        before = inodes(folder / "cold")
        rerun, printed = ekflow_run(cold)
        recomputed = sum(1 for name, inode in inodes(folder / "cold").items() if before.get(name) != inode)
    import numba

    print(
        f"campaign benchmark: {arguments.runs} runs of taylor_green nx {arguments.nx}, t_end {arguments.t_end:g}, "
        f"implicit2; {arguments.workers} workers x 1 thread; {os.cpu_count()} cores, numba default "
        f"{numba.config.NUMBA_NUM_THREADS} threads; load average before: {LOAD_BEFORE}"
    )
    rows = [
        (f"(a) one after another, one process, {numba.config.NUMBA_NUM_THREADS} numba threads", one_by_one),
        ("(a1) one after another, one process, 1 numba thread", one_thread),
        ("(b) ekflow run, end to end (cluster start included)", end_to_end),
        ("(c) campaign on a started, warmed cluster", on_warm_cluster),
    ]
    print(f"  {'what':<58}{'seconds':>9}{'vs (a)':>8}{'vs (a1)':>9}")
    for label, seconds in rows:
        print(f"  {label:<58}{seconds:>9.2f}{one_by_one / seconds:>8.2f}{one_thread / seconds:>9.2f}")
    print(f"  {'rerun of the finished campaign (ekflow run, a process)':<58}{rerun:>9.2f}")
    speedup = one_by_one / end_to_end
    print(
        f"  goal (a)/(b) >= 1.8: {'met' if speedup >= 1.8 else 'not met'} ({speedup:.2f}); "
        f"rerun < 2 s: {'met' if rerun < 2.0 else 'not met'}; runs recomputed by the rerun: {recomputed}"
    )
    skipped = [line.strip() for line in printed.splitlines() if line.strip().startswith("skipped")]
    print(f"  rerun summary row: {skipped[0] if skipped else '?'}")
    print(f"  load average after: {_load()}")


def _load() -> str:
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


LOAD_BEFORE = _load()

if __name__ == "__main__":
    main()
