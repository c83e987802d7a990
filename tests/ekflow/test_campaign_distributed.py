"""Campaigns beyond one process: a single-node SLURM through sbatch, and a scheduler by address.

SLURM (:mod:`localslurm`: munged, slurmctld and slurmd started here, in a private folder): a
campaign runs through sbatch and its job is scancel'd mid-run, then resumed; another job runs
past its walltime (one minute, SLURM's least; slurmctld looks every 30 s, so it ends 60-90 s
after it started, and it starts first and runs while the other tests do). Without root or the
packages these tests skip with the reason.

Address: a dask scheduler and worker started as separate processes, in another folder. The worker runs in its own mount namespace with an empty ``tmpfs`` over the folder the
campaigns write to, so it cannot see the output at all (as on a cluster without a shared file
system): ``output_mode: auto`` must pick ``driver`` there, and ``shared`` must refuse. Where
``unshare --mount`` is not allowed (not root, or a container without ``CAP_SYS_ADMIN``) the
worker shares the file system, the two tests that need the separation skip saying so, and
the driver-mode test runs with ``output_mode: driver`` given.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import psutil
import pytest
import xarray as xr

import localslurm
from ekflow.campaigns.records import inspect_folder, known_entries
from ekflow.campaigns.store import Layout, read_manifest

REPOSITORY = Path(__file__).resolve().parents[2]
WORKER = [sys.executable, "-m", "distributed.cli.dask_worker", "--nworkers", "1", "--nthreads", "1", "--no-dashboard"]


SLURM_CLUSTER = 'cluster: {{host: 127.0.0.1, slurm: {{cores: 1, memory: "1GiB", jobs: 1, walltime: "00:01:00"}}}}'


@pytest.fixture(scope="module")
def slurm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[localslurm.SingleNode]:
    """A single-node SLURM for this module; ``SLURM_CONF`` points this process and its children at it."""
    why = localslurm.missing()
    if why:
        pytest.skip(f"no single-node SLURM: {why}")
    folder = tmp_path_factory.mktemp("slurm")
    node = localslurm.SingleNode(folder / "node")
    try:
        node.start()
    except (RuntimeError, OSError, subprocess.SubprocessError) as error:
        node.stop()
        pytest.skip(f"no single-node SLURM: {error}")
    previous = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(node.conf)
    try:
        yield node
    finally:
        node.stop()
        if previous is None:
            os.environ.pop("SLURM_CONF", None)
        else:
            os.environ["SLURM_CONF"] = previous


class Walltime:
    """The walltime campaign, started at once and checked by the module's last test."""

    def __init__(self, folder: Path, process: subprocess.Popen) -> None:
        self.folder, self.output, self.process = folder, folder / "out", process


@pytest.fixture(scope="module")
def walltime(slurm: localslurm.SingleNode, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Walltime]:
    """``ekflow run`` of a short run and one far longer than its job's one-minute walltime."""
    folder = tmp_path_factory.mktemp("walltime")
    path = folder / "walltime.yaml"
    path.write_text(
        "name: walltime\nscene: taylor_green\nparameters: {nx: 16, Re: 10.0, dt: 0.001}\nsweep: {grid: {t_end: [0.05, 1000.0]}}\n"
        + SLURM_CLUSTER.format()
        + "\nretries: 0\noutput: out\n"
    )
    process = _ekflow("run", "walltime.yaml", cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        yield Walltime(folder, process)
    finally:
        process.kill()
        process.wait(timeout=30)


def _statuses(output: Path) -> list[tuple[str, str]]:
    return [(entry["status"], entry["reason"]) for entry in read_manifest(Layout(output))["runs"]]


def test_a_campaign_through_sbatch_whose_job_is_cancelled_resumes(slurm: localslurm.SingleNode, walltime: Walltime, tmp_path: Path) -> None:
    runs = 4
    (tmp_path / "cancel.yaml").write_text(
        "name: cancel\nscene: taylor_green\nparameters: {nx: 24, t_end: 1.5}\nsweep: {grid: {Re: [10, 20, 30, 40]}}\n"
        + SLURM_CLUSTER.format()
        + "\nretries: 0\noutput: out\n"
    )
    output = tmp_path / "out"
    first = _ekflow("run", "cancel.yaml", cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(_run_files(output)) < 2 and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.05)
        (job,) = [job for job, state in slurm.jobs(tmp_path).items() if state == "RUNNING"] or [""]
        assert job, f"the campaign's job is not running: {slurm.jobs()}"
        assert slurm.run("scancel", job).returncode == 0
        out, err = first.communicate(timeout=120)
    finally:
        first.kill()
    assert first.returncode == 1, out + err
    assert "cluster: SLURM, 1 jobs of 1 cores" in out
    assert slurm.jobs()[job] == "CANCELLED"
    kept = _run_files(output)
    # the run going on when the job ends may still finish within the job's KillWait (2 s)
    assert 2 <= len(kept) < runs, "the kill must land half-way for this test to mean anything"
    ended = _statuses(output)
    assert sorted(status for status, _ in ended) == ["failed"] * (runs - len(kept)) + ["ok"] * len(kept)
    lost = (
        rf"its worker was lost while running it, and no worker is left \(SLURM job {job} CANCELLED\); the next 'ekflow run' runs it",
        rf"worker lost while running it \(SLURM job {job} CANCELLED\): KilledWorker: .*",
        rf"not run, and no worker is left \(SLURM job {job} CANCELLED\); the next 'ekflow run' runs it",
    )
    for status, reason in ended:
        assert status == "ok" or any(re.fullmatch(pattern, reason) for pattern in lost), reason
    interrupted = [reason for _, reason in ended if "lost while running it" in reason]
    assert len(interrupted) == 1 or len(kept) == 3, ended  # the run going on failed, unless it finished

    second = _ekflow("run", "cancel.yaml", cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = second.communicate(timeout=180)
    assert second.returncode == 0, out + err
    after = _run_files(output)
    assert len(after) == runs and {name: after[name] for name in kept} == kept  # nothing recomputed
    todo = runs - len(kept)
    assert re.search(rf"^\s+skipped\s+{len(kept)}\s", out, re.MULTILINE) and f"[{todo}/{todo}]" in out, out
    assert [status for status, _ in _statuses(output)] == ["ok"] * runs
    assert {entry["written_by"] for entry in read_manifest(Layout(output))["runs"]} == {"worker"}


class Remote:
    """A scheduler address, the folder campaigns go in, and whether the worker is blind to it."""

    def __init__(self, address: str, campaigns: Path, isolated: bool, why: str) -> None:
        self.address, self.campaigns, self.isolated, self.why = address, campaigns, isolated, why

    def campaign(self, name: str, grid: str, mode: str | None = None, runs: str = "nx: 16, t_end: 0.05") -> Path:
        path = self.campaigns / f"{name}.yaml"
        mode_line = f"output_mode: {mode}\n" if mode else ""
        path.write_text(
            f"name: {name}\nscene: taylor_green\nparameters: {{{runs}}}\nsweep: {{grid: {{{grid}}}}}\n"
            f"cluster: {{address: {self.address!r}}}\nretries: 0\n{mode_line}output: {self.campaigns / name}\n"
        )
        return path


def _can_isolate() -> tuple[bool, str]:
    if shutil.which("unshare") is None:
        return False, "unshare (util-linux) is not installed"
    probe = subprocess.run(
        ["unshare", "--mount", "--propagation", "private", "sh", "-c", "mount -t tmpfs none /mnt && umount /mnt"],
        capture_output=True,
        text=True,
    )
    if probe.returncode:
        return False, f"unshare --mount with a tmpfs is not allowed here ({' '.join(probe.stderr.split())[:120]})"
    return True, ""


def _ekflow(*arguments: str, **options) -> subprocess.Popen:
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "ekflow.cli", *arguments], env=environment, text=True, **options)


class Dask:
    """A ``dask scheduler`` and one ``dask worker`` started as processes of their own, and their log."""

    def __init__(self, folder: Path, isolate: Path | None = None) -> None:
        """Start both in ``folder``; ``isolate``: a folder the worker sees as an empty tmpfs (its own mount namespace)."""
        scheduler_file = folder / "scheduler.json"
        environment = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(REPOSITORY)}
        self.logs = open(folder / "dask.log", "w")
        self.worker: subprocess.Popen | None = None
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(scheduler_file)],
            cwd=folder, env=environment, stdout=self.logs, stderr=subprocess.STDOUT,
        )  # fmt: skip
        worker_command = WORKER + ["--scheduler-file", str(scheduler_file), "--local-directory", str(folder / "work")]
        if isolate is not None:
            inner = f"mount -t tmpfs ekflow-no-view {isolate} && exec " + " ".join(worker_command)
            worker_command = ["unshare", "--mount", "--propagation", "private", "sh", "-c", inner]
        try:
            deadline = time.monotonic() + 60
            while not scheduler_file.is_file() and time.monotonic() < deadline:
                time.sleep(0.1)
            self.address = json.loads(scheduler_file.read_text())["address"]
            self.worker = subprocess.Popen(worker_command, cwd=folder, env=environment, stdout=self.logs, stderr=subprocess.STDOUT)
        except BaseException:
            self.stop()
            raise

    def stop(self, which: str = "both") -> None:
        """SIGKILL the scheduler, the worker (and their children), or both."""
        chosen = {"scheduler": [self.scheduler], "worker": [self.worker], "both": [self.worker, self.scheduler]}[which]
        for process in chosen:
            if process is not None and process.poll() is None:
                for child in psutil.Process(process.pid).children(recursive=True):
                    child.kill()
                process.kill()
                process.wait(timeout=30)
        if which == "both":
            self.logs.close()


@pytest.fixture(scope="module")
def remote(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Remote]:
    """``dask scheduler`` and ``dask worker`` run from another folder; the worker cannot see ``campaigns``."""
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    campaigns = tmp_path_factory.mktemp("campaigns")
    isolated, why = _can_isolate()
    dask = Dask(elsewhere, campaigns if isolated else None)
    try:
        from distributed import Client

        with Client(dask.address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
            # warm: the first run must not pay the imports; and check what the worker sees
            seen = client.run(lambda: (os.getcwd(), os.listdir(str(campaigns))))
        assert [cwd for cwd, _ in seen.values()] == [str(elsewhere)]
        if isolated:
            assert [listing for _, listing in seen.values()] == [[]]
        yield Remote(dask.address, campaigns, isolated, why)
    finally:
        dask.stop()


def _run_files(output: Path) -> dict[str, tuple[int, int]]:
    return {path.name: (path.stat().st_ino, path.stat().st_mtime_ns) for path in (output / "runs").glob("*.nc")}


def test_auto_mode_stores_every_run_from_a_worker_that_cannot_see_the_output(remote: Remote) -> None:
    if not remote.isolated:
        pytest.skip(f"needs a worker without a view of the output: {remote.why}")
    path = remote.campaign("auto", "Re: [1.0, 2.0, 3.0]")
    run = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0, out + err
    assert f"cluster: scheduler {remote.address}" in out
    manifest = read_manifest(Layout(remote.campaigns / "auto"))
    assert [(entry["status"], entry["written_by"]) for entry in manifest["runs"]] == [("ok", "driver")] * 3
    assert len(_run_files(remote.campaigns / "auto")) == 3
    with xr.open_dataset(remote.campaigns / "auto" / "campaign.nc") as collected:
        assert list(collected["status"].values) == ["ok"] * 3


def test_shared_mode_refuses_a_worker_that_cannot_see_the_output(remote: Remote) -> None:
    if not remote.isolated:
        pytest.skip(f"needs a worker without a view of the output: {remote.why}")
    path = remote.campaign("shared", "Re: [1.0]", mode="shared")
    run = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = run.communicate(timeout=120)
    assert run.returncode == 1, out + err
    (entry,) = read_manifest(Layout(remote.campaigns / "shared"))["runs"]
    assert entry["status"] == "failed" and not entry["file_written"]
    assert re.fullmatch(
        rf"output_mode shared: this worker \(host \S+\) cannot see the output folder {remote.campaigns / 'shared'}; "
        r"allowed: output_mode driver or auto for workers without a shared file system",
        entry["reason"],
    ), entry["reason"]


def test_a_driver_mode_campaign_killed_and_rerun_loses_and_recomputes_nothing(remote: Remote) -> None:
    runs = 6
    path = remote.campaign("driver", "Re: [10, 20, 30, 40, 50, 60]", mode="driver", runs="nx: 24, t_end: 0.8")
    output = remote.campaigns / "driver"
    first = _ekflow("run", str(path), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(_run_files(output)) < 2 and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.05)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        first.kill()
    before = _run_files(output)
    assert 2 <= len(before) < runs, "the kill must land half-way for this test to mean anything"
    assert (output / ".lock").is_file()  # left by the SIGKILL; the rerun takes it over

    second = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = second.communicate(timeout=180)
    assert second.returncode == 0, out + err
    assert "taking over the stale lock" in err and "its process is gone" in err
    after = _run_files(output)
    assert len(after) == runs
    assert {name: after[name] for name in before} == before  # not one stored run recomputed
    assert re.search(rf"^\s+skipped\s+{len(before)}\s", out, re.MULTILINE), out
    assert f"[{runs - len(before)}/{runs - len(before)}]" in out  # the rerun ran only the rest
    manifest = read_manifest(Layout(output))
    assert [entry["status"] for entry in manifest["runs"]] == ["ok"] * runs
    computed_now = {entry["key"] for entry in manifest["runs"]} - {name[:-3] for name in before}
    assert {entry["written_by"] for entry in manifest["runs"] if entry["key"] in computed_now} == {"driver"}
    assert [item.name for item in (output / "runs").iterdir() if item.suffix != ".nc"] == []  # no fragments


def test_a_job_past_its_walltime_fails_its_run_and_keeps_the_rest(slurm: localslurm.SingleNode, walltime: Walltime) -> None:
    out, err = walltime.process.communicate(timeout=240)
    assert walltime.process.returncode == 1, out + err
    (job,) = [job for job, state in slurm.jobs(walltime.folder).items() if state == "TIMEOUT"]
    (short, long) = _statuses(walltime.output)
    assert long[0] == "failed" and "lost while running it" in long[1] and f"(SLURM job {job} TIMEOUT)" in long[1], long
    # the short run ran first, or waited behind the long one on the job's one worker
    assert short in [("ok", ""), ("failed", f"not run, and no worker is left (SLURM job {job} TIMEOUT); the next 'ekflow run' runs it")], short
    layout = Layout(walltime.output)
    keys = [entry["key"] for entry in read_manifest(layout)["runs"]]
    state = inspect_folder(layout, keys, known_entries(layout))
    assert keys[1] in state.unfinished  # the next 'ekflow run' runs it again
    assert (keys[0] in state.finished) == (short[0] == "ok")


def test_a_campaign_whose_scheduler_is_killed_ends_in_one_line_and_resumes_on_another(tmp_path: Path) -> None:
    """SIGKILL of the scheduler mid-campaign: the driver ends (non-zero, one line, no traceback); a rerun
    against a new scheduler keeps every stored run, recomputes none of them and finishes the rest."""
    runs = 6
    first = Dask(_folder(tmp_path / "first"))
    output = tmp_path / "killed"
    path = tmp_path / "killed.yaml"

    def write(address: str) -> None:
        path.write_text(
            "name: killed\nscene: taylor_green\nparameters: {nx: 24, t_end: 0.8}\nsweep: {grid: {Re: [10, 20, 30, 40, 50, 60]}}\n"
            f"cluster: {{address: {address!r}}}\nretries: 0\noutput: {output}\n"
        )

    try:
        write(first.address)
        run = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 120
        while len(_run_files(output)) < 2 and time.monotonic() < deadline and run.poll() is None:
            time.sleep(0.05)
        first.stop("scheduler")
        out, err = run.communicate(timeout=120)
    finally:
        first.stop()
    before = _run_files(output)
    assert 2 <= len(before) < runs, "the kill must land half-way for this test to mean anything"
    assert run.returncode != 0, out + err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "ERROR" not in err, err
    assert [line for line in lines if not line.startswith("warning: cluster.address")] == [lines[-1]], err
    assert re.fullmatch(r"ekflow: error: cluster: the scheduler was lost \(scheduler-connection-lost\); the finished runs are kept, "
                        r"and the next 'ekflow run' runs the \d others", lines[-1]), err

    second = Dask(_folder(tmp_path / "second"))
    try:
        write(second.address)
        rerun = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out, err = rerun.communicate(timeout=180)
    finally:
        second.stop()
    assert rerun.returncode == 0, out + err
    after = _run_files(output)
    assert len(after) == runs and {name: after[name] for name in before} == before
    assert [status for status, _ in _statuses(output)] == ["ok"] * runs
    for file in (output / "runs").glob("*.nc"):
        with xr.open_dataset(file) as dataset:
            assert dataset.attrs["status"] == "ok"


def _folder(path: Path) -> Path:
    path.mkdir(parents=True)
    return path
