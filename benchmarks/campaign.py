"""Benchmark of the campaign service's throughput: a campaign against the same runs one by one.

    python benchmarks/campaign.py --nx 96            # 8 equal taylor_green runs (~1.5 s each)
    python benchmarks/campaign.py --quickstart       # campaigns/quickstart.yaml: 24 mixed runs
    python benchmarks/campaign.py --tiny 1000        # 1000 taylor_green nx 16 runs, t_end 0.1
    python benchmarks/campaign.py --tiny 1000 --tiny-t-end 0.3   # longer tiny runs
    python benchmarks/campaign.py --tiny 1000 --tiny-run-ms 50   # tiny runs of 50 ms here now
    python benchmarks/campaign.py --nx 96 --timeline # also where a cold ekflow run spends its time
    python benchmarks/campaign.py --repeat 3         # the measurement 3 times, and the medians
    python benchmarks/campaign.py --where --repeat 3 # one run in a plain process against one in a worker

Every ratio is of two times measured in the same invocation (the machine may be shared):

1. Serial: every run of the campaign one after another in this process (``run_scene`` and the
   atomic write, as a worker does), after a warm-up that compiles or loads numba's kernels,
   with numba's default threads (a) and with 1 thread (a1); the best of the two is "serial".
2. ``ekflow run FILE`` as a fresh process (b): start to exit, cluster start, worker start-up,
   the runs, ``campaign.nc`` and the shutdown included (numba's cache is warm: the warm-up of
   1. filled it).
3. Equal runs only: the campaign on a cluster started and warmed beforehand (c), and a rerun
   of the finished campaign (a fresh process: it must recompute nothing). With ``--tiny``:
   (c), and the same with one run per task (c0, ``batch_seconds=0``), one after the other.
4. With ``--timeline``: (b) again (t), through ``benchmarks/_campaign_timeline.py``, which
   timestamps its phases in every process: the campaign process's imports and validation, the
   forkserver ready to fork, the cluster up, the warm-up, each run in each worker, the
   results and the exit. It prints three spans: the start-up (to the first run), the runs
   (against (d)) and the end.
5. The machine's own parallel time for the runs (d): as many plain processes as workers,
   started together, each running its share one after another (no dask); serial / (d) is
   what the machine gives now, its other users' load included, and the share of it that (b)
   reaches is the campaign's own overhead.

Speed-ups: serial / (b), and the runs' summed ``wall_time`` in (a1) over (b). With
``--tiny``: (b) against the summed ``wall_time`` of its own runs over the workers, and against
(a1) over the workers ((a1) of the first 100 runs, scaled to all: a run's file write and
dataset, outside its ``wall_time``, included); (d) there runs 400 of the runs, scaled. A run's
``wall_time`` follows the machine's speed of the moment: ``--tiny-run-ms 50`` first measures
the ``t_end`` whose runs take 50 ms here now (:func:`tiny_t_end`), the goal's run length.
Goals (docs/performance.md, "Campaigns"): >= 1.45 for 8 equal runs of ~1.5 s, >= 1.5 for the
quickstart, <= 1.5 for 1000 runs of 0.05 s.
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
from ekflow.campaigns.clusters import QUIET_WORKERS, local_cluster  # noqa: E402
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
    only every count-th run from index on (with ``sample``: the first ``sample / count`` of
    them, scaled to the whole share).
    """
    import numba

    everything = expand_runs(load_campaign(path))
    runs = everything[:sample] if sample else everything
    scale = len(everything) / len(runs)
    if share is not None:
        mine = everything[share[0] :: share[1]]
        runs = mine[: max(1, sample // share[1])] if sample else mine
        scale = len(mine) / len(runs)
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


def tiny_t_end(seconds: float, runs: int = 8) -> float:
    """The taylor_green nx 16 ``t_end`` whose runs take ``seconds`` of ``wall_time`` here now.

    A straight line through the median ``wall_time`` of ``runs`` runs at t_end 0.2 and at 0.6
    (after a warm-up), one numba thread as in a worker, solved for ``seconds``; rounded to 0.01.
    """
    import numba

    default = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        run_scene("taylor_green", {"nx": 16, "t_end": 0.1})
        times = {}
        for t_end in (0.2, 0.6):
            times[t_end] = statistics.median(
                float(run_scene("taylor_green", {"nx": 16, "t_end": t_end, "Re": 100.0 + index})[0]["wall_time"])
                for index in range(runs))
    finally:
        numba.set_num_threads(default)
    slope = (times[0.6] - times[0.2]) / 0.4
    return round(max(0.05, 0.2 + (seconds - times[0.2]) / slope), 2)


def plain_processes(path: Path, folder: Path, workers: int, sample: int = 0) -> float:
    """Seconds until ``workers`` plain processes, started together, each ran its share of the runs.

    Each process warms up, then runs every ``workers``-th run with one numba thread and
    reports the time of that loop; the longest is the machine's parallel time for the runs
    now (its other load included), with no dask, start-up or scheduling in it. ``sample``:
    the processes run that many runs together, and their times are scaled to all runs.
    """
    script = (
        "import sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); import campaign; "
        "print(campaign.serial(Path(sys.argv[2]), Path(sys.argv[3]), threads=1, share=(int(sys.argv[4]), int(sys.argv[5])), "
        "sample=int(sys.argv[6]) or None)[0])"
    )
    environment = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    arguments = [str(Path(__file__).parent), str(path), str(folder)]
    processes = [
        subprocess.Popen([sys.executable, "-c", script, *arguments, str(index), str(workers), str(sample)], env=environment,
                         stdout=subprocess.PIPE, text=True)
        for index in range(workers)
    ]
    return max(float(process.communicate()[0].split()[-1]) for process in processes)


def _warm() -> None:
    from ekflow.scenes import run_scene as warm_run

    warm_run("taylor_green", {"nx": 8, "t_end": 0.01})


def campaign_warm(path: Path, workers: int, batch_seconds: float | None = None) -> float:
    """Seconds for the campaign on a cluster started and warmed beforehand (``batch_seconds``: run_campaign's)."""
    from distributed import Client

    cluster = local_cluster(workers, 1, retries=1, dashboard_address=":0")
    try:
        with Client(cluster) as client:
            client.run(_warm)
            start = time.perf_counter()
            options = {} if batch_seconds is None else {"batch_seconds": batch_seconds}
            outcome = run_campaign(load_campaign(path), client=client, stream=io.StringIO(), **options)
            elapsed = time.perf_counter() - start
    finally:
        cluster.close()
    assert outcome.exit_code() == 0, outcome.statuses()
    return elapsed


def ekflow_run(path: Path, environment: dict[str, str] | None = None) -> tuple[float, str, str, dict[str, float]]:
    """Seconds of ``ekflow run FILE`` as a fresh process, what it printed on stdout and stderr, and when.

    The last: seconds from the start to its ``cluster:`` line (the cluster is up), to its
    first and to its last run's line.
    """
    environment = {**os.environ, **(environment or {})}
    environment["PYTHONPATH"] = str(REPOSITORY) + os.pathsep + environment.get("PYTHONPATH", "")
    error_file = tempfile.TemporaryFile(mode="w+")  # read at the end: a pipe could fill meanwhile
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-m", "ekflow.cli", "run", str(path)], env=environment,
                               stdout=subprocess.PIPE, stderr=error_file, text=True)
    lines, phases = [], {}
    assert process.stdout is not None
    for line in process.stdout:
        now = time.perf_counter() - start
        lines.append(line)
        if line.startswith("cluster:"):
            phases.setdefault("cluster up", now)
        elif line.startswith("["):
            phases.setdefault("first run ended", now)
            phases["last run ended"] = now
    process.wait()
    elapsed = time.perf_counter() - start
    error_file.seek(0)
    errors = error_file.read()
    error_file.close()
    if process.returncode != 0:
        raise SystemExit(f"ekflow run failed ({process.returncode}): {errors.strip()}")
    return elapsed, "".join(lines), errors, phases


def timed_run(path: Path, folder: Path) -> tuple[float, dict[str, float], dict[str, float]]:
    """``ekflow run FILE`` as a fresh process with its timeline (:mod:`_campaign_timeline`).

    Returns its seconds, the timeline's moments (seconds after the process was started) and
    the workers' totals (:func:`_campaign_timeline.phases`).
    """
    import _campaign_timeline

    log_file = folder / "timeline.log"  # the script names it to its forkserver and workers
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parent), str(REPOSITORY), environment.get("PYTHONPATH", "")])
    started = time.time()
    subprocess.run([sys.executable, _campaign_timeline.__file__, str(log_file), "run", str(path)], env=environment,
                   stdout=subprocess.DEVNULL, check=True)
    elapsed = time.time() - started
    moments, workers = _campaign_timeline.phases(log_file, started)
    return elapsed, moments, workers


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
        runs, nx, t_end = (arguments.tiny, 16, arguments.tiny_t_end) if arguments.tiny else (arguments.runs, arguments.nx, arguments.t_end)
        cold = equal_campaign(folder, "cold", runs, nx, t_end, arguments.workers)
        warm = equal_campaign(folder, "warm", runs, nx, t_end, arguments.workers)
    if not arguments.tiny:
        row["(a) serial"], _ = serial(cold, folder)
    sample = TINY_SAMPLE if arguments.tiny else None
    row["(a1) serial, 1 thread"], row["(a1) summed wall_time"] = serial(cold, folder, threads=1, sample=sample)
    row["(d) plain processes"] = plain_processes(cold, folder, 2 if arguments.quickstart else arguments.workers, 4 * sample if sample else 0)
    row["(b) ekflow run"], printed, errors, phases = ekflow_run(cold)
    for name, seconds in phases.items():
        row[f"(b) {name}"] = seconds
    row["(b) summed wall_time"], row["runs"] = summed_wall_time(folder / "cold")
    row["stderr lines"] = len(errors.splitlines())
    if errors:
        print(f"(b) printed on stderr:\n{errors}", file=sys.stderr)
    if arguments.timeline:
        timed = quickstart_campaign(folder, "timed") if arguments.quickstart else equal_campaign(
            folder, "timed", runs, nx, t_end, arguments.workers)
        row["(t) timed ekflow run"], moments, workers = timed_run(timed, folder)
        row.update({f"(t) {name}": value for name, value in {**moments, **workers}.items()})
    if arguments.tiny:  # what grouping the tiny runs gives: the same campaign, one run per task
        row["(c0) warm, one run a task"] = campaign_warm(equal_campaign(folder, "single", runs, nx, t_end, arguments.workers),
                                                          arguments.workers, batch_seconds=0)
        row["(c) warm cluster"] = campaign_warm(warm, arguments.workers)
    if not arguments.tiny and not arguments.quickstart:
        row["(c) warm cluster"] = campaign_warm(warm, arguments.workers)
        before = inodes(folder / "cold")
        row["rerun"], _, _, _ = ekflow_run(cold)
        row["recomputed"] = sum(1 for name, inode in inodes(folder / "cold").items() if before.get(name) != inode)
    row["load after"] = os.getloadavg()[0]
    return row


def report(arguments: argparse.Namespace, rows: list[dict[str, Any]]) -> None:
    import numba

    workers = 2 if arguments.quickstart else arguments.workers
    if arguments.quickstart:
        what = "campaigns/quickstart.yaml (24 mixed ek_corners runs)"
    elif arguments.tiny:
        what = f"{arguments.tiny} runs of taylor_green nx 16, t_end {arguments.tiny_t_end:g}"
    else:
        what = f"{arguments.runs} runs of taylor_green nx {arguments.nx}, t_end {arguments.t_end:g}, implicit2"
    print(f"campaign benchmark: {what}; {workers} workers; {os.cpu_count()} cores, numba default "
          f"{numba.config.NUMBA_NUM_THREADS} threads; {len(rows)} repeat(s), medians")
    median = {name: statistics.median(row[name] for row in rows) for name in rows[0]}
    for name, value in median.items():
        print(f"  {name:<32}{value:>10.2f}")
    if arguments.timeline:
        timeline(rows, workers)
    speedups = []
    for row in rows:
        best = min(row.get("(a) serial", float("inf")), row["(a1) serial, 1 thread"])
        speedups.append((best / row["(b) ekflow run"], row["(a1) summed wall_time"] / row["(b) ekflow run"]))
    if arguments.tiny:
        for label, reference in (("(b) summed wall_time", "(b) summed wall_time"), ("(a1) serial, 1 thread", "(a1) serial, 1 thread")):
            values = [row["(b) ekflow run"] / (row[reference] / workers) for row in rows]
            each = ", ".join(f"{value:.2f}" for value in values)
            print(f"  (b) / ({label} / workers): median {statistics.median(values):.2f} (each: {each}); goal <= 1.5")
        mean_run = statistics.median(row["(b) summed wall_time"] / row["runs"] for row in rows)
        print(f"  a run's mean wall_time in (b)   {mean_run * 1e3:.1f} ms (the goal is for runs of 50 ms)")
        grouped = [row["(c0) warm, one run a task"] / row["(c) warm cluster"] for row in rows]
        print(f"  (c0) / (c): grouping tiny runs   median {statistics.median(grouped):.2f} (each: "
              f"{', '.join(f'{value:.2f}' for value in grouped)})")
        caps = [row["(a1) serial, 1 thread"] / row["(d) plain processes"] for row in rows]
        shares = [row["(d) plain processes"] / row["(b) ekflow run"] for row in rows]
        print(f"  machine now: (a1) / (d)         median {statistics.median(caps):.2f}; (b) takes "
              f"{statistics.median([1 / share for share in shares]):.2f} times (d)")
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


def timeline(rows: list[dict[str, Any]], workers: int) -> None:
    """(t) as three spans, medians: start-up (to the first run), the runs against (d), the end (after the last run)."""
    def median(function: Any) -> float:
        return statistics.median(function(row) for row in rows)

    start = median(lambda row: row["(t) first run begins"])
    phase = median(lambda row: row["(t) last run ends"] - row["(t) first run begins"])
    end = median(lambda row: row["(t) timed ekflow run"] - row["(t) last run ends"])
    idle = median(lambda row: row["(t) idle in run phase"] / workers)
    paths = median(lambda row: row["(t) forkserver ready"]), median(lambda row: row["(t) cluster starts"])
    print(f"  (t) start-up {start:.2f} s (forkserver ready {paths[0]:.2f} s, campaign process starts the cluster at "
          f"{paths[1]:.2f} s), runs {phase:.2f} s ((d) {median(lambda row: row['(d) plain processes']):.2f} s; a worker "
          f"idle {idle:.2f} s of them), end {end:.2f} s")


def timed_runs(nx: int, t_end: float, count: int) -> list[dict[str, float]]:
    """``count`` taylor_green runs here after a warm-up, each with its wall time, this thread's CPU
    time, the process's system time and its minor page faults (``getrusage``)."""
    import resource

    from ekflow.campaigns.task import pin_numba_threads

    pin_numba_threads()
    run_scene("taylor_green", {"nx": 8, "t_end": 0.01, "scheme": "implicit2"})  # the kernels compiled or loaded
    measured = []
    for index in range(count):
        before, cpu = resource.getrusage(resource.RUSAGE_SELF), time.thread_time()
        dataset, _ = run_scene("taylor_green", {"nx": nx, "t_end": t_end, "scheme": "implicit2", "Re": 100.0 + index})
        after = resource.getrusage(resource.RUSAGE_SELF)
        measured.append({"wall_time": float(dataset["wall_time"]), "thread cpu": time.thread_time() - cpu,
                         "system": after.ru_stime - before.ru_stime, "minor faults": after.ru_minflt - before.ru_minflt})
    return measured


WHERE = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import campaign

if __name__ == "__main__":
    nx, t_end, count, processes, kind = float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
    if kind == "process":
        print(json.dumps(campaign.timed_runs(int(nx), t_end, count)))
    else:
        from distributed import Client
        if kind == "worker-dask":  # dask's own profiler and event-loop tick, as without QUIET_WORKERS
            campaign.QUIET_WORKERS.clear()
        cluster = campaign.local_cluster(processes, 1, retries=0, dashboard_address=":0")
        with Client(cluster) as client:
            client.wait_for_workers(processes)
            futures = [client.submit(campaign.timed_runs, int(nx), t_end, count, workers=[worker], pure=False)
                       for worker in client.scheduler_info()["workers"]]
            print(json.dumps([entry for future in futures for entry in future.result()]))
        cluster.close()
"""


def where(nx: int, t_end: float, repeats: int) -> None:
    """One run's cost by where it runs: a plain process, a campaign worker, a worker with dask's
    own profiler and event-loop tick (without ``QUIET_WORKERS``), and a worker whose
    environment has dask's ``MALLOC_TRIM_THRESHOLD_=65536`` (what ``pre-spawn-environ`` gives
    a forkserver), one at a time and two at once; each process or worker does 2 runs, the
    conditions interleaved ``repeats`` times. Medians over all runs."""
    kinds = ("process", "worker", "worker, dask's profiler and tick", "worker, MALLOC_TRIM_THRESHOLD_")
    conditions = [(kind, processes) for processes in (1, 2) for kind in kinds]
    measured: dict[tuple[str, int], list[dict[str, float]]] = {condition: [] for condition in conditions}
    loads = [os.getloadavg()[0]]
    base = {name: value for name, value in os.environ.items() if not name.startswith("MALLOC_")}
    for _ in range(repeats):
        for kind, processes in conditions:
            environment = {**base, "NUMBA_NUM_THREADS": "1"}
            if "MALLOC" in kind:
                environment["MALLOC_TRIM_THRESHOLD_"] = "65536"
            mode = {"process": "process", "worker, dask's profiler and tick": "worker-dask"}.get(kind, "worker")
            command = [sys.executable, "-c", WHERE, str(Path(__file__).parent), str(nx), str(t_end), "2", str(processes), mode]
            copies = processes if kind == "process" else 1
            started = [subprocess.Popen(command, env=environment, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                       for _ in range(copies)]
            for process in started:
                measured[(kind, processes)] += json.loads(process.communicate()[0].splitlines()[-1])
            loads.append(os.getloadavg()[0])
    print(f"one taylor_green nx {nx} run (t_end {t_end:g}, implicit2, 1 numba thread) by where it runs; {repeats} repeat(s), "
          f"load {min(loads):.1f}-{max(loads):.1f}; medians over runs")
    print(f"  {'where':<38}{'at once':>8}{'wall_time s':>13}{'thread cpu s':>14}{'system s':>10}{'minor faults':>14}")
    for (kind, processes), entries in measured.items():
        values = [statistics.median(entry[name] for entry in entries) for name in ("wall_time", "thread cpu", "system", "minor faults")]
        print(f"  {kind:<38}{processes:>8}{values[0]:>13.2f}{values[1]:>14.2f}{values[2]:>10.3f}{values[3]:>14.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=8, help="equal runs (default 8)")
    parser.add_argument("--nx", type=int, default=96, help="taylor_green resolution (default 96)")
    parser.add_argument("--t-end", type=float, default=1.0, help="taylor_green final time (default 1)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    parser.add_argument("--quickstart", action="store_true", help="campaigns/quickstart.yaml instead of equal runs")
    parser.add_argument("--tiny", type=int, default=0, metavar="N", help="N tiny taylor_green runs (nx 16) instead of equal runs")
    parser.add_argument("--tiny-t-end", type=float, default=0.1, help="the tiny runs' final time (default 0.1)")
    parser.add_argument("--tiny-run-ms", type=float, default=0.0, metavar="MS",
                        help="instead: the t_end whose tiny runs take MS ms here now (measured first; the goal's runs: 50)")
    parser.add_argument("--repeat", type=int, default=1, help="measure this many times (default 1)")
    parser.add_argument("--where", action="store_true", help="one run's cost in a process and in a worker instead")
    parser.add_argument("--timeline", action="store_true", help="also (t): (b) again with the timeline of its processes")
    arguments = parser.parse_args()
    if arguments.where:
        where(arguments.nx, arguments.t_end, arguments.repeat)
        return
    if arguments.tiny and arguments.tiny_run_ms:
        arguments.tiny_t_end = tiny_t_end(arguments.tiny_run_ms / 1e3)
        print(f"tiny runs of {arguments.tiny_run_ms:g} ms here now: t_end {arguments.tiny_t_end:g}", flush=True)
    rows = []
    for _ in range(arguments.repeat):
        with tempfile.TemporaryDirectory(prefix="ekflow-campaign-benchmark-") as temporary:
            rows.append(measure(arguments, Path(temporary)))
    report(arguments, rows)


if __name__ == "__main__":
    main()
