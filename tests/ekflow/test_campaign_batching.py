"""Tiny runs several to a dask task: each still has its own file, record and status, and a fault stays its own."""

from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

import ekflow
from ekflow.campaigns import expand_runs, load_campaign, run_campaign
from ekflow.campaigns.schedule import BALANCE, MAX_BATCH, Batcher
from ekflow.campaigns.task import execute_run

# Re 1, 2, ...: equal estimates, so the runs keep this order; enough for batches once the
# first tasks (single runs, sent before any run was measured) have ended
RUNS = 120


def _campaign(tmp_path: Path, runs: int = RUNS, extra: dict[str, Any] | None = None, name: str = "b"):
    path = tmp_path / f"{name}.yaml"
    document = {
        "name": name, "scene": "taylor_green", "parameters": {"nx": 8, "t_end": 0.02},
        "sweep": {"grid": {"Re": [float(1 + index) for index in range(runs)]}}, "output": str(tmp_path / name), **(extra or {}),
    }
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return load_campaign(path)


def _measured(runs, seconds: float) -> dict[str, dict[str, Any]]:
    return {run.key: {"status": "ok", "wall_time": seconds} for run in runs}


def test_tiny_runs_are_grouped_and_long_ones_go_alone(tmp_path: Path) -> None:
    runs = expand_runs(_campaign(tmp_path, runs=2000))
    # nothing measured yet: one run per task
    assert [len(Batcher(runs).take(2)) for _ in range(3)] == [1, 1, 1]
    # 10 ms each: a task takes up to MAX_BATCH of them (0.64 s of 1 s)
    tiny = Batcher(runs, _measured(runs, 0.01))
    sizes = []
    while tiny.pending:
        sizes.append(len(tiny.take(2)))
    assert sum(sizes) == 2000 and sizes[0] == MAX_BATCH
    # the tail is cut finer, so that both workers finish together: the last tasks are single runs
    assert sizes[-1] == 1 and sizes == sorted(sizes, reverse=True)
    # at most a 1/(BALANCE x threads) share of what is left goes in one task
    few = Batcher(runs[:40], _measured(runs, 0.01))
    assert len(few.take(2)) == int(40 / (BALANCE * 2))
    # runs of half a second and more go alone, and batch_seconds 0 batches nothing
    assert len(Batcher(runs, _measured(runs, 0.5)).take(2)) == 1
    assert len(Batcher(runs, _measured(runs, 0.01), batch_seconds=0).take(2)) == 1
    # a failed run's time is no measure
    assert len(Batcher(runs, {run.key: {"status": "failed", "wall_time": 0.01} for run in runs}).take(2)) == 1


def _tasks(folder: Path) -> list[tuple[str, str]]:  # folder: the one holding the output
    """(run key, dask task) of every run that began, in order, as _recording_task wrote them."""
    return [tuple(line.split(" ", 1)) for line in (folder / "tasks.txt").read_text().splitlines()]  # type: ignore[misc]


def _recording_task(scene: str, parameters: dict[str, Any], run_file: str, relative_path: str, command: str, **options: Any) -> dict[str, Any]:
    """execute_run, writing down which dask task ran it.

    With a file ``FAULT`` beside the output folder (``raise``, ``kill`` or ``hang``), the first run
    that is not the first of its task has that fault, once (its key goes to ``FAULTED``).
    """
    from distributed import get_worker

    folder, key = Path(run_file).parent.parent.parent, Path(run_file).stem  # the output's folder
    task = str(get_worker().get_current_task())
    with open(folder / "tasks.txt", "a") as record:
        record.write(f"{key} {task}\n")
    position = sum(seen == task for _, seen in _tasks(folder))
    fault = (folder / "FAULT").read_text().strip() if (folder / "FAULT").exists() else ""
    if fault and position >= 2:
        try:
            descriptor = os.open(folder / "FAULTED", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            descriptor = None
        if descriptor is not None:
            os.write(descriptor, key.encode())
            os.close(descriptor)
            if fault == "raise":
                raise ValueError("this run's own fault")
            from ekflow.campaigns.task import _announce

            _announce(key, "begin")
            _announce(key, "start")
            time.sleep(0.5)  # the announcements on their way
            if fault == "kill":  # the worker dies in the middle of the batch, inside this run
                os._exit(1)
            time.sleep(600)  # hangs inside this run
    return execute_run(scene, parameters, run_file, relative_path, command, **options)


def _with_fault(tmp_path: Path, fault: str) -> Path:
    (tmp_path / "FAULT").write_text(fault)
    return tmp_path


def _files(output: Path) -> dict[str, int]:
    return {path.stem: path.stat().st_ino for path in (output / "runs").glob("*.nc")}


def test_a_batch_records_each_run_and_one_failing_run_fails_alone(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path)
    folder, output = _with_fault(tmp_path, "raise"), tmp_path / "b"
    outcome = run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task)
    runs = expand_runs(campaign)
    failing = (folder / "FAULTED").read_text()
    statuses = outcome.statuses()
    assert statuses[failing] == "failed" and "this run's own fault" in outcome.entries[failing]["reason"]
    assert {status for key, status in statuses.items() if key != failing} == {"ok"}
    assert outcome.exit_code() == 1
    # the tiny runs went several to a task, the failing one among others, and ran once each
    tasks = _tasks(folder)
    assert len(tasks) == RUNS and len({task for _, task in tasks}) < 0.75 * RUNS
    # each run has its own file (but the failed one), entry and row of campaign.nc, whole
    assert set(_files(output)) == {run.key for run in runs} - {failing}
    manifest = {entry["key"]: entry for entry in json.loads((output / "manifest.json").read_text())["runs"]}
    assert set(manifest) == {run.key for run in runs}
    for key in _files(output):
        with ekflow.open_run(output / "runs" / f"{key}.nc") as dataset:
            dataset.load()
        assert manifest[key]["sha256"] and manifest[key]["file_written"]
    assert int((ekflow.open_campaign(output)["status"] == "ok").sum()) == RUNS - 1
    # a rerun runs the failed run again (it has no file) and nothing else
    before = _files(output)
    again = run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task)
    assert again.computed == [failing] and again.exit_code() == 0
    assert {key: inode for key, inode in _files(output).items() if key != failing} == before


def _idle(client) -> None:
    """Wait until no worker executes anything (a cancelled batch runs on to its end)."""
    deadline = time.monotonic() + 60
    while any(client.run(lambda dask_worker: len(dask_worker.state.executing)).values()) and time.monotonic() < deadline:
        time.sleep(0.1)


def test_a_driver_killed_in_the_middle_resumes_without_recomputing_any_file(client, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ekflow.campaigns import execute as execute_module

    campaign = _campaign(tmp_path)
    output = tmp_path / "b"
    original = execute_module._Recorder.record
    recorded: list[str] = []

    class Killed(BaseException):
        pass

    def record_then_die(self, run, summary):  # 60 runs recorded (some of them in batches), then the driver is gone
        original(self, run, summary)
        recorded.append(run.key)
        if len(recorded) == 60:
            raise Killed

    monkeypatch.setattr(execute_module._Recorder, "record", record_then_die)
    # as after a SIGKILL: no manifest or campaign.nc written at the end, the journal left as it is
    monkeypatch.setattr(execute_module, "_write_results_if_needed", lambda *arguments: False)
    with pytest.raises(Killed):
        run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task)
    monkeypatch.undo()
    _idle(client)
    written = _files(output)
    ran = dict(_tasks(tmp_path))
    assert len({ran[key] for key in recorded}) < len(recorded)  # some of the recorded runs shared a task
    journal = [json.loads(line) for line in (output / "journal.jsonl").read_text().splitlines()]
    assert [entry["key"] for entry in journal] == recorded and set(recorded) <= set(written)
    again = run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task)
    # every run with a file is taken as it is, recorded or not; only the others run
    assert set(again.computed).isdisjoint(written) and len(again.computed) == RUNS - len(written)
    assert {key: inode for key, inode in _files(output).items() if key in written} == written
    assert again.exit_code() == 0 and len(_files(output)) == RUNS


@pytest.mark.parametrize("allowed_failures", [1, 0], ids=["batch-retried", "batch-given-up"])
def test_a_worker_lost_in_the_middle_of_a_batch_loses_at_most_the_run_it_was_running(
    client, tmp_path: Path, allowed_failures: int
) -> None:
    client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", allowed_failures))
    client.wait_for_workers(2, timeout=60)
    campaign = _campaign(tmp_path)
    folder = _with_fault(tmp_path, "kill")
    try:
        outcome = run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task)
    finally:
        client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", 1))
    killer = (folder / "FAULTED").read_text()
    statuses = outcome.statuses()
    if allowed_failures:  # dask ran the batch again elsewhere: it skipped the runs it had written
        assert set(statuses.values()) == {"ok"}
    else:
        assert statuses[killer] == "failed" and "worker lost while running it" in outcome.entries[killer]["reason"]
        assert {status for key, status in statuses.items() if key != killer} == {"ok"}
    tasks = _tasks(folder)
    batch = dict(tasks)[killer] if allowed_failures == 0 else next(task for key, task in tasks if key == killer)
    before = [key for key, task in tasks[: tasks.index((killer, batch))] if task == batch]
    # the runs of its batch before the killer ran once, and were recorded from their files
    assert before and all(sum(key == seen for seen, _ in tasks) == 1 for key in before)
    assert all(outcome.entries[key]["sha256"] and outcome.entries[key]["status"] == "ok" for key in before)
    client.wait_for_workers(2, timeout=60)


def test_a_run_past_run_timeout_in_a_batch_fails_alone(client, tmp_path: Path) -> None:
    # long enough for a restarted worker's first run, which loads the kernels from numba's cache
    campaign = _campaign(tmp_path, extra={"run_timeout": 10})
    folder = _with_fault(tmp_path, "hang")
    start = time.monotonic()
    outcome = run_campaign(campaign, client=client, stream=io.StringIO(), task=_recording_task, poll_interval=0.1)
    assert time.monotonic() - start < 120
    hung = (folder / "FAULTED").read_text()
    statuses = outcome.statuses()
    assert outcome.entries[hung]["reason"] == "timeout after 10 s"
    assert {status for key, status in statuses.items() if key != hung} == {"ok"}
    # the runs of its batch before it ran once; those after it were sent again, in another task
    tasks = _tasks(folder)
    batch = dict(tasks)[hung]
    assert all(sum(key == seen for seen, _ in tasks) == 1 for key, task in tasks if task == batch)
    client.wait_for_workers(2, timeout=60)
