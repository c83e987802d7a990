"""Benchmark of the campaign service's throughput: a campaign against the same runs one by one.

    python benchmarks/campaign.py --nx 96            # 8 equal taylor_green runs (~1.5 s each)
    python benchmarks/campaign.py --quickstart       # campaigns/quickstart.yaml: 24 mixed runs
    python benchmarks/campaign.py --tiny 1000        # 1000 taylor_green runs of ~0.05 s
    python benchmarks/campaign.py --repeat 3         # the measurement 3 times, and the medians

Every ratio is of two times measured in the same invocation (the machine may be shared):

1. Serial: every run of the campaign one after another in this process (``run_scene`` and the
   atomic write, as a worker does), after a warm-up that compiles or loads numba's kernels,
   with numba's default threads (a) and with 1 thread (a1); the best of the two is "serial".
2. ``ekflow run FILE`` as a fresh process (b): start to exit, cluster start, worker start-up,
   the runs, ``campaign.nc`` and the shutdown included (numba's cache is warm: the warm-up of
   1. filled it).
3. Equal runs only: the campaign on a cluster started and warmed beforehand (c), and a rerun
   of the finished campaign (a fresh process: it must recompute nothing).
4. The machine's own parallel time for the runs (d): as many plain processes as workers,
   started together, each running its share one after another (no dask); serial / (d) is
   what the machine gives now, its other users' load included, and the share of it that (b)
   reaches is the campaign's own overhead.

Speed-ups: serial / (b), and the runs' summed ``wall_time`` in (a1) over (b). With
``--tiny``: (b) against the summed ``wall_time`` of its own runs over the workers, and against
(a1) over the workers ((a1) of the first 100 runs, scaled to all: a run's file write and
dataset, outside its ``wall_time``, included). Goals (docs/performance.md, "Campaigns"): >= 1.45 for 8 equal runs of ~1.5 s, >= 1.5
for the quickstart, <= 1.5 for 1000 runs of 0.05 s.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPOSITORY = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPOSITORY))

from ekflow.campaigns import expand_runs, load_campaign, run_campaign  # noqa: E402
from ekflow.campaigns.clusters import local_cluster  # noqa: E402
from ekflow.campaigns.warmup import warm_up, warmup_plan  # noqa: E402
from ekflow.scenes import run_scene  # noqa: E402
from ekflow.storage import write_netcdf_atomically  # noqa: E402

TINY_SAMPLE = 100
EQUAL = """\
name: {name}
scene: taylor_green
parameters: {{nx: {nx}, t_end: {t_end}, scheme: implicit2}}
sweep:
  grid:
    Re: [{reynolds}]
cluster: {{workers: {workers}, threads_per_worker: 1}}
output: {output}
"""


def equal_campaign(folder: Path, name: str, runs: int, nx: int, t_end: float, workers: int) -> Path:
    """A campaign file of ``runs`` equal taylor_green runs (Re 100 + i) writing into ``folder/name``."""
    reynolds = ", ".join(str(100 + index) for index in range(runs))
    path = folder / f"{name}.yaml"
    path.write_text(EQUAL.format(name=name, nx=nx, t_end=t_end, reynolds=reynolds, workers=workers, output=folder / name))
    return path


def quickstart_campaign(folder: Path, name: str) -> Path:
    """``campaigns/quickstart.yaml`` with its output in ``folder/name``."""
    text = (REPOSITORY / "campaigns" / "quickstart.yaml").read_text()
    lines = [line for line in text.splitlines() if not line.startswith(("output:", "name:"))]
    path = folder / f"{name}.yaml"
    path.write_text("\n".join(lines + [f"name: {name}", f"output: {folder / name}"]) + "\n")
    return path


def serial(
    path: Path, folder: Path, threads: int | None = None, sample: int | None = None, share: tuple[int, int] | None = None
) -> tuple[float, float]:
    """Seconds to run every run of the campaign one after another here, and their summed ``wall_time``.

    ``threads``: numba's threads for the solver's parallel loops (default: all cores, as
    numba starts); a campaign worker has ``threads_per_worker`` of them. ``sample``: run
    only the first this many, and scale both times to all runs. ``share`` = (index, count):
    only every count-th run from index on, unscaled.
    """
    import numba

    everything = expand_runs(load_campaign(path))
    runs = everything[:sample] if sample else everything
    scale = len(everything) / len(runs)
    if share is not None:
        runs, scale = everything[share[0] :: share[1]], 1.0
    default = numba.get_num_threads()
    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    try:
        warm_up(warmup_plan(runs))  # numba's compilation is not the runs' cost
        start = time.perf_counter()
        summed = 0.0
        for run in runs:
            dataset, _ = run_scene(run.scene, run.parameters)
            summed += float(dataset["wall_time"])
            write_netcdf_atomically(dataset, folder / "serial" / f"{run.key}.nc")
        return scale * (time.perf_counter() - start), scale * summed
    finally:
        numba.set_num_threads(default)


def plain_processes(path: Path, folder: Path, workers: int) -> float:
    """Seconds until ``workers`` plain processes, started together, each ran its share of the runs.

    Each process warms up, then runs every ``workers``-th run with one numba thread and
    reports the time of that loop; the longest is the machine's parallel time for the runs
    now (its other load included), with no dask, start-up or scheduling in it.
    """
    script = (
        "import sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); import campaign; "
        "print(campaign.serial(Path(sys.argv[2]), Path(sys.argv[3]), threads=1, share=(int(sys.argv[4]), int(sys.argv[5])))[0])"
    )
    environment = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    arguments = [str(Path(__file__).parent), str(path), str(folder)]
    processes = [
        subprocess.Popen([sys.executable, "-c", script, *arguments, str(index), str(workers)], env=environment,
                         stdout=subprocess.PIPE, text=True)
        for index in range(workers)
    ]
    return max(float(process.communicate()[0].split()[-1]) for process in processes)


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


def ekflow_run(path: Path, environment: dict[str, str] | None = None) -> tuple[float, str, str]:
    """Seconds of ``ekflow run FILE`` as a fresh process, and what it printed on stdout and stderr."""
    environment = {**os.environ, **(environment or {})}
    environment["PYTHONPATH"] = str(REPOSITORY) + os.pathsep + environment.get("PYTHONPATH", "")
    start = time.perf_counter()
    finished = subprocess.run([sys.executable, "-m", "ekflow.cli", "run", str(path)], env=environment, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if finished.returncode != 0:
        raise SystemExit(f"ekflow run failed ({finished.returncode}): {finished.stderr.strip()}")
    return elapsed, finished.stdout, finished.stderr


def summed_wall_time(output: Path) -> tuple[float, int]:
    """The summed ``wall_time`` of a finished campaign's runs (its manifest), and how many."""
    runs = json.loads((output / "manifest.json").read_text())["runs"]
    return sum(float(entry.get("wall_time") or 0.0) for entry in runs), len(runs)


def inodes(folder: Path) -> dict[str, int]:
    return {path.name: path.stat().st_ino for path in (folder / "runs").glob("*.nc")}


def measure(arguments: argparse.Namespace, folder: Path) -> dict[str, Any]:
    """One measurement of every row, in a fresh temporary folder."""
    row: dict[str, Any] = {"load before": os.getloadavg()[0]}
    if arguments.quickstart:
        cold = quickstart_campaign(folder, "cold")
    else:
        runs, nx, t_end = (arguments.tiny, 16, 0.1) if arguments.tiny else (arguments.runs, arguments.nx, arguments.t_end)
        cold = equal_campaign(folder, "cold", runs, nx, t_end, arguments.workers)
        warm = equal_campaign(folder, "warm", runs, nx, t_end, arguments.workers)
    if not arguments.tiny:
        row["(a) serial"], _ = serial(cold, folder)
    sample = TINY_SAMPLE if arguments.tiny else None
    row["(a1) serial, 1 thread"], row["(a1) summed wall_time"] = serial(cold, folder, threads=1, sample=sample)
    if not arguments.tiny:
        row["(d) plain processes"] = plain_processes(cold, folder, 2 if arguments.quickstart else arguments.workers)
    row["(b) ekflow run"], printed, errors = ekflow_run(cold)
    row["(b) summed wall_time"], row["runs"] = summed_wall_time(folder / "cold")
    row["stderr lines"] = len(errors.splitlines())
    if not arguments.tiny and not arguments.quickstart:
        row["(c) warm cluster"] = campaign_warm(warm, arguments.workers)
        before = inodes(folder / "cold")
        row["rerun"], _, _ = ekflow_run(cold)
        row["recomputed"] = sum(1 for name, inode in inodes(folder / "cold").items() if before.get(name) != inode)
    row["load after"] = os.getloadavg()[0]
    return row


def report(arguments: argparse.Namespace, rows: list[dict[str, Any]]) -> None:
    import numba

    workers = 2 if arguments.quickstart else arguments.workers
    if arguments.quickstart:
        what = "campaigns/quickstart.yaml (24 mixed ek_corners runs)"
    elif arguments.tiny:
        what = f"{arguments.tiny} runs of taylor_green nx 16, t_end 0.1"
    else:
        what = f"{arguments.runs} runs of taylor_green nx {arguments.nx}, t_end {arguments.t_end:g}, implicit2"
    print(f"campaign benchmark: {what}; {workers} workers; {os.cpu_count()} cores, numba default "
          f"{numba.config.NUMBA_NUM_THREADS} threads; {len(rows)} repeat(s), medians")
    median = {name: statistics.median(row[name] for row in rows) for name in rows[0]}
    for name, value in median.items():
        print(f"  {name:<32}{value:>10.2f}")
    speedups = []
    for row in rows:
        best = min(row.get("(a) serial", float("inf")), row["(a1) serial, 1 thread"])
        speedups.append((best / row["(b) ekflow run"], row["(a1) summed wall_time"] / row["(b) ekflow run"]))
    if arguments.tiny:
        for label, reference in (("(b) summed wall_time", "(b) summed wall_time"), ("(a1) serial, 1 thread", "(a1) serial, 1 thread")):
            values = [row["(b) ekflow run"] / (row[reference] / workers) for row in rows]
            each = ", ".join(f"{value:.2f}" for value in values)
            print(f"  (b) / ({label} / workers): median {statistics.median(values):.2f} (each: {each}); goal <= 1.5")
        return
    goal = 1.5 if arguments.quickstart else 1.45
    for index, label in ((0, "best serial / (b)"), (1, "(a1) summed wall_time / (b)")):
        values = [pair[index] for pair in speedups]
        each = ", ".join(f"{value:.2f}" for value in values)
        print(f"  {label:<32}median {statistics.median(values):.2f} (each: {each}); goal >= {goal}")
    caps = [min(row["(a) serial"], row["(a1) serial, 1 thread"]) / row["(d) plain processes"] for row in rows]
    shares = [pair[0] / cap for pair, cap in zip(speedups, caps)]
    print(f"  {'machine now: best serial / (d)':<32}median {statistics.median(caps):.2f}; "
          f"(b) reaches {statistics.median(shares):.0%} of it")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=8, help="equal runs (default 8)")
    parser.add_argument("--nx", type=int, default=96, help="taylor_green resolution (default 96)")
    parser.add_argument("--t-end", type=float, default=1.0, help="taylor_green final time (default 1)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    parser.add_argument("--quickstart", action="store_true", help="campaigns/quickstart.yaml instead of equal runs")
    parser.add_argument("--tiny", type=int, default=0, metavar="N", help="N runs of ~0.05 s instead of equal runs")
    parser.add_argument("--repeat", type=int, default=1, help="measure this many times (default 1)")
    arguments = parser.parse_args()
    rows = []
    for _ in range(arguments.repeat):
        with tempfile.TemporaryDirectory(prefix="ekflow-campaign-benchmark-") as temporary:
            rows.append(measure(arguments, Path(temporary)))
    report(arguments, rows)


if __name__ == "__main__":
    main()
