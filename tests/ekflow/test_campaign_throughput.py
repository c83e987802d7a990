"""What makes campaigns fast: run order, warm-up plans, worker layout, task names, a free dashboard port."""

from __future__ import annotations

import io
import logging
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from dask.utils import key_split

from ekflow.campaigns import expand_runs, load_campaign, run_campaign
from ekflow.campaigns.clusters import _free_dashboard
from ekflow.campaigns.dispatch import QUEUED_BELOW, _in_flight, task_name
from ekflow.campaigns.schedule import costliest_first
from ekflow.campaigns.schema import ClusterSpec, local_layout
from ekflow.campaigns.warmup import PLUGIN_NAME, forget_workers, prepare_workers, warmup_plan
from ekflow.scenes import SCENES
from ekflow.scenes.porous_image import WARMUP_IMAGE
from ekflow.scenes.scene import WARMUP_NX, WARMUP_STEADY_RTOL

REPOSITORY = Path(__file__).resolve().parents[2]


def _campaign(tmp_path: Path, sweep: dict[str, Any], parameters: dict[str, Any], scene: str = "taylor_green", name: str = "c"):
    path = tmp_path / f"{name}.yaml"
    document = {"name": name, "scene": scene, "parameters": parameters, "sweep": sweep, "output": str(tmp_path / name)}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return load_campaign(path)


def test_runs_go_costliest_first_by_the_scenes_estimate_and_by_measured_times(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, {"grid": {"nx": [16, 64, 32], "t_end": [0.1, 0.4]}}, {"dt": 0.01})
    runs = expand_runs(campaign)
    ordered = costliest_first(runs)
    # cost: nx^2 particles x t_end/dt steps
    assert [(run.parameters["nx"], run.parameters["t_end"]) for run in ordered] == [
        (64, 0.4), (64, 0.1), (32, 0.4), (16, 0.4), (32, 0.1), (16, 0.1)
    ]
    # an earlier invocation's wall times win over the estimate
    reverse = {run.key: {"status": "ok", "wall_time": float(position + 1)} for position, run in enumerate(ordered)}
    assert costliest_first(runs, reverse) == ordered[::-1]
    # and scale it for the runs without one: a run measured at 1 s is costlier than one estimated at half its cost
    smallest, largest = ordered[-1], ordered[0]
    rescaled = costliest_first(runs, {largest.key: {"status": "ok", "wall_time": 1.0}})
    assert rescaled[0] is largest and rescaled[-1] is smallest
    # a failed run's wall time is no measure of its cost
    failed = {smallest.key: {"status": "failed", "wall_time": 100.0}}
    assert costliest_first(runs, failed) == ordered


def test_the_quickstart_warms_up_with_one_tiny_run_per_code_path() -> None:
    runs = expand_runs(load_campaign(REPOSITORY / "campaigns" / "quickstart.yaml"))
    plan = warmup_plan(runs)
    # the kernels differ by scheme and by charged (PB solved) or uncharged blocks; not by Re or nx
    assert sorted((overrides["scheme"], overrides["zeta"] == 0) for _, overrides in plan) == [
        ("implicit1", False), ("implicit1", True), ("implicit2", False), ("implicit2", True)
    ]
    for scene, overrides in plan:
        assert scene == "ek_corners" and overrides["nx"] <= WARMUP_NX
        assert overrides["t_end"] == pytest.approx(2 * overrides["dt"])  # two steps
        assert overrides["method"] == "march"


@pytest.mark.parametrize("path", sorted((REPOSITORY / "campaigns").glob("*.yaml")), ids=lambda path: path.stem)
def test_every_shipped_campaign_has_a_warm_up_plan_its_scene_accepts(path: Path) -> None:
    """Each warm-up is tiny: two steps of a march (runs to steady state have no ``t_end``,
    ``speed_vs_error_eof_channel``: theirs still has two), a loose steady solve, or a Poisson–Boltzmann
    solve at a coarse ``nx``; an image scene's on a generated image of its dimension."""
    runs = expand_runs(load_campaign(path))
    plan = warmup_plan(runs)
    assert plan
    for scene, overrides in plan:
        resolved = SCENES[scene].resolve(overrides)
        if "size" in resolved:  # a generated electrode
            assert resolved["size"] == WARMUP_IMAGE["size"] and resolved["dim"] == SCENES[runs[0].scene].estimated_dimension(runs[0].parameters)
        else:
            assert resolved["nx"] <= WARMUP_NX
        if resolved.get("method") == "steady":
            assert resolved["steady_rtol"] == WARMUP_STEADY_RTOL
        elif "t_end" in resolved:
            assert resolved["t_end"] == pytest.approx(2 * resolved["dt"]) and resolved["t_end"] > 0
        else:
            assert scene == "gouy_chapman"  # no time: one solve


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_scenes_warm_up_of_its_defaults_is_a_run_its_scene_accepts(name: str) -> None:
    """A warm-up its scene refused would be skipped in silence (``warm_up``), and the first runs would pay."""
    scene, overrides = SCENES[name].warmup_run(SCENES[name].resolve({}))
    resolved = SCENES[scene].resolve(overrides)
    assert resolved.get("nx", WARMUP_NX) <= WARMUP_NX and resolved.get("size", WARMUP_IMAGE["size"]) == WARMUP_IMAGE["size"]


def test_numba_threads_fill_the_cores_unless_the_campaign_says() -> None:
    cores = os.cpu_count() or 1
    assert local_layout(ClusterSpec(), runs=1) == (1, cores)  # one long run: every core for it
    assert local_layout(ClusterSpec(), runs=10 * cores) == (cores, 1)
    assert local_layout(ClusterSpec(workers=1), runs=5) == (1, cores)
    assert local_layout(ClusterSpec(threads_per_worker=1, threads_given=True), runs=1) == (1, 1)
    workers, threads = local_layout(ClusterSpec(), runs=3)
    assert workers * threads <= max(cores, 1) and workers == min(3, cores)


def test_a_campaign_file_that_gives_threads_keeps_them(tmp_path: Path) -> None:
    path = tmp_path / "t.yaml"
    path.write_text(f"name: t\nscene: taylor_green\nsweep: {{grid: {{Re: [1]}}}}\ncluster: {{threads_per_worker: 1}}\noutput: {tmp_path / 't'}\n")
    assert load_campaign(path).cluster.threads_given
    path.write_text(f"name: t\nscene: taylor_green\nsweep: {{grid: {{Re: [1]}}}}\ncluster: {{workers: 1}}\noutput: {tmp_path / 't'}\n")
    assert not load_campaign(path).cluster.threads_given


def test_task_names_carry_the_scene_and_swept_values_minus_signs_included(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, {"grid": {"zeta": [-4.0], "Re": [0.02]}}, {"nx": 16}, scene="ek_corners")
    (run,) = expand_runs(campaign)
    name = task_name(run)
    assert name == "ek_corners zeta=\u22124 Re=0.02"
    # the dashboard's name of the dask key dispatch gives it
    assert key_split(f"{name}-0-{run.key}-abcdefab") == name


def test_a_taken_dashboard_port_gives_way_to_a_free_one_quietly() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert _free_dashboard(f"127.0.0.1:{port}") == "127.0.0.1:0"
    assert _free_dashboard(f"127.0.0.1:{port}") == f"127.0.0.1:{port}"
    assert _free_dashboard("127.0.0.1:0") == "127.0.0.1:0"


def test_an_empty_numba_cache_is_seen_as_cold(tmp_path: Path) -> None:
    script = "import ekflow.scenes; from ekflow.campaigns.warmup import cache_is_cold; print(cache_is_cold())"
    environment = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    printed = subprocess.run([sys.executable, "-c", script], env=environment, capture_output=True, text=True, check=True)
    assert printed.stdout.strip() == "True"


def _ordered_task(scene: str, parameters: dict[str, Any], run_file: str, relative_path: str, command: str, **_: Any) -> dict[str, Any]:
    """A run that records when it started, where, and its nx, and takes a little time."""
    with open(Path(run_file).parent.parent / "starts.txt", "a") as record:
        record.write(f"{time.time()!r} {os.getpid()} {parameters['nx']}\n")
    time.sleep(0.2)
    return {"status": "failed", "reason": "not a real run", "file_written": False}


def test_dask_starts_the_runs_in_the_order_sent(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, {"grid": {"nx": [8, 40, 16, 32, 24, 12]}}, {"t_end": 0.01})
    run_campaign(campaign, client=client, stream=io.StringIO(), task=_ordered_task)
    starts = sorted((float(when), pid, int(nx)) for when, pid, nx in
                    (line.split() for line in (tmp_path / "c" / "starts.txt").read_text().splitlines()))
    # nothing measured yet: one task per worker, the two costliest
    assert sorted(nx for _, _, nx in starts[:2]) == [32, 40] and len({pid for _, pid, _ in starts[:2]}) == 2
    # then (the runs end without a time: two per worker) each worker takes its tasks in the order sent
    for worker in {pid for _, pid, _ in starts}:
        mine = [nx for _, pid, nx in starts if pid == worker]
        assert mine == sorted(mine, reverse=True), starts
    assert sorted(nx for _, _, nx in starts) == [8, 12, 16, 24, 32, 40]


def test_tasks_in_flight_are_one_per_worker_thread_unless_the_next_run_is_short() -> None:
    # nothing ended yet: one per thread, whatever the runs are (a second would wait behind an unmeasured first)
    assert _in_flight(2, None, 0) == 2
    # ended without a measured time (a task that reports none): two per thread
    assert _in_flight(2, None, 3) == 4
    assert _in_flight(2, QUEUED_BELOW / 2, 0) == 4 and _in_flight(2, QUEUED_BELOW, 5) == 2 and _in_flight(2, 3.0, 5) == 2
    # a SLURM cluster whose workers have not come yet counts as one thread
    assert _in_flight(0, None, 0) == 1 and _in_flight(0, 0.01, 1) == 2


def test_a_campaign_with_nothing_to_warm_up_leaves_no_error_in_the_schedulers_log(client, tmp_path: Path) -> None:
    # the scheduler logs a traceback for a plugin taken off that it never had
    campaign = _campaign(tmp_path, {"grid": {"nx": [8, 12]}}, {"t_end": 0.01})
    errors: list[logging.LogRecord] = []
    handler = logging.Handler(logging.ERROR)
    handler.emit = errors.append  # type: ignore[method-assign]
    logger = logging.getLogger("distributed")
    logger.addHandler(handler)
    try:
        run_campaign(campaign, client=client, stream=io.StringIO(), task=_ordered_task)
    finally:
        logger.removeHandler(handler)
    assert [record.getMessage() for record in errors] == []


def test_workers_are_warmed_up_and_a_shared_cluster_keeps_no_plugin(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, {"grid": {"Re": [1.0, 2.0]}}, {"nx": 10, "t_end": 0.02})
    plan = warmup_plan(expand_runs(campaign))
    assert len(plan) == 1

    def has_plugin(dask_worker: Any) -> bool:
        return PLUGIN_NAME in dask_worker.plugins

    prepare_workers(client, plan, io.StringIO())
    assert set(client.run(has_plugin).values()) == {True}
    forget_workers(client)
    assert set(client.run(has_plugin).values()) == {False}
    # a campaign on a given client leaves none behind either, and names its tasks for the dashboard
    from distributed import get_task_stream

    with get_task_stream(client) as stream:
        outcome = run_campaign(campaign, client=client, stream=io.StringIO())
    assert outcome.exit_code() == 0
    assert set(client.run(has_plugin).values()) == {False}
    assert {"taylor_green Re=1", "taylor_green Re=2"} <= {key_split(task["key"]) for task in stream.data}


def _cli(arguments: list[str], **options: Any) -> subprocess.Popen:
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-m", "ekflow.cli", *arguments], env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, **options,
    )


def test_a_normal_run_prints_nothing_on_stderr_and_ctrl_c_one_line_with_exit_130(tmp_path: Path) -> None:
    quick = tmp_path / "quick.yaml"
    quick.write_text(f"name: quick\nscene: taylor_green\nparameters: {{nx: 10, t_end: 0.02}}\nsweep: {{grid: {{Re: [1, 2, 3]}}}}\n"
                     f"cluster: {{workers: 2}}\noutput: {tmp_path / 'quick'}\n")
    finished = _cli(["run", str(quick)])
    out, err = finished.communicate(timeout=300)
    assert finished.returncode == 0, err
    assert err == ""  # no warning, no nanny killing a worker at the end
    assert [line.split("]")[0] for line in out.splitlines() if line.startswith("[")] == ["[1/3", "[2/3", "[3/3"]

    slow = tmp_path / "slow.yaml"
    slow.write_text(f"name: slow\nscene: taylor_green\nparameters: {{nx: 48, t_end: 5.0}}\nsweep: {{grid: {{Re: [1, 2, 3, 4]}}}}\n"
                    f"cluster: {{workers: 2}}\noutput: {tmp_path / 'slow'}\n")
    # Ctrl-C on a terminal reaches the whole process group: the campaign and its workers
    running = _cli(["run", str(slow)], start_new_session=True)
    assert running.stdout is not None
    for line in running.stdout:
        if line.startswith("cluster:"):
            break
    time.sleep(2.0)  # the workers are warming up or running
    os.killpg(running.pid, 2)
    out, err = running.communicate(timeout=120)
    assert running.returncode == 130
    assert err.splitlines() == [f"ekflow: interrupted; 'ekflow run {slow}' resumes"]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_each_run_gets_its_line_and_the_bar_reaches_the_total(
    client, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    campaign = _campaign(tmp_path, {"grid": {"Re": [1.0, 2.0, 3.0]}}, {"nx": 10, "t_end": 0.02})
    bar, out = _Terminal(), _Terminal()
    monkeypatch.setattr(sys, "stderr", bar)
    assert run_campaign(campaign, client=client, stream=out).exit_code() == 0
    lines = [line for line in out.getvalue().splitlines() if line.startswith("[")]
    assert [line.split("]")[0] for line in lines] == ["[1/3", "[2/3", "[3/3"]
    drawn = bar.getvalue().split("\r")
    assert "100%" in drawn[-1] and drawn[-1].endswith("\n")


WORKER_MALLOC = """
import os, resource
from distributed import Client
from ekflow.campaigns.clusters import local_cluster

def faults():
    import numpy
    environ = open("/proc/self/environ", "rb").read().split(b"\\0")  # the forkserver's, as started
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        numpy.ones(1 << 17)  # 1 MiB, allocated and freed
    return [entry.decode() for entry in environ if entry.startswith(b"MALLOC_")], resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

if __name__ == "__main__":
    cluster = local_cluster(1, 1, retries=0, dashboard_address=":0")
    with Client(cluster) as client:
        print(repr(list(client.run(faults).values())[0]))
    cluster.close()
"""


def test_workers_keep_glibcs_adaptive_malloc(tmp_path: Path) -> None:
    """dask's MALLOC_TRIM_THRESHOLD_ would reach the forkserver, and fix glibc's mmap threshold in every worker.

    Then each array above 128 KiB is mapped afresh and faulted in page by page: 200 arrays of
    1 MiB, 256 pages each, fault about 51 000 times; with glibc's own thresholds, the memory
    of the first is reused.
    """
    script = tmp_path / "malloc_probe.py"
    script.write_text(WORKER_MALLOC)
    environment = {name: value for name, value in os.environ.items() if not name.startswith("MALLOC_")}
    environment["PYTHONPATH"] = str(REPOSITORY) + os.pathsep + environment.get("PYTHONPATH", "")
    printed = subprocess.run([sys.executable, str(script)], env=environment, capture_output=True, text=True, timeout=300, check=True)
    variables, faults = eval(printed.stdout.strip().splitlines()[-1])  # noqa: S307 - our own repr
    assert variables == [] and faults < 5000, (variables, faults)
