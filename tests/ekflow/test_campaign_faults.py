"""Runs that hang or lose their worker: recorded, and the campaign still completes."""

from __future__ import annotations

import io
import os
import signal
import threading
import time
from pathlib import Path

import pytest

import ekflow
from ekflow.campaigns import load_campaign, run_campaign


def _campaign(tmp_path: Path, sweep: str, extra: str = ""):
    path = tmp_path / "f.yaml"
    path.write_text(
        f"name: f\nscene: taylor_green\nparameters: {{nx: 32}}\nsweep:\n{sweep}{extra}output: {tmp_path / 'f'}\n"
    )
    return load_campaign(path)


@pytest.mark.parametrize("allowed_failures", [1, 0], ids=["retries-1", "retries-0"])
def test_a_run_past_run_timeout_is_failed_and_the_others_finish(client, tmp_path: Path, allowed_failures: int) -> None:
    # t_end 500 takes minutes; 0.01 a few milliseconds. With retries 0, the runs queued on the
    # hung run's worker when it is restarted go back to the queue instead of failing with it.
    client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", allowed_failures))
    client.wait_for_workers(2, timeout=60)
    campaign = _campaign(tmp_path, "  grid:\n    t_end: [500.0, 0.01, 0.02]\n", "run_timeout: 3\n")
    start = time.monotonic()
    try:
        outcome = run_campaign(campaign, client=client, stream=io.StringIO(), poll_interval=0.1)
    finally:
        client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", 1))
    assert time.monotonic() - start < 60
    collected = ekflow.open_campaign(tmp_path / "f")
    assert collected["status"].sel(t_end=500.0).item() == "failed"
    assert collected["reason"].sel(t_end=500.0).item() == "timeout after 3 s"
    assert collected["path"].sel(t_end=500.0).item() == ""
    assert list(collected["status"].sel(t_end=[0.01, 0.02]).values) == ["ok", "ok"]
    assert outcome.exit_code() == 1
    # the hung worker was restarted: the cluster has its two workers and runs again
    client.wait_for_workers(2, timeout=60)
    assert client.submit(sum, [1, 2], pure=False).result(timeout=60) == 3


def _kill_a_busy_worker(client, stop: threading.Event) -> bool:
    """SIGKILL the first worker seen running one of our runs; ``True`` once done."""
    pids = client.run(os.getpid)
    while not stop.is_set():
        for worker, keys in client.processing().items():
            if any(str(key).startswith("taylor_green Re=") for key in keys) and worker in pids:
                time.sleep(0.3)  # inside the run, not before it
                os.kill(pids[worker], signal.SIGKILL)
                return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("allowed_failures", [1, 0], ids=["retried", "recorded-failed"])
def test_a_killed_worker_is_retried_or_recorded_and_the_campaign_completes(
    client, tmp_path: Path, allowed_failures: int
) -> None:
    # what retries sets when the campaign starts its own cluster; here the shared one's
    client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", allowed_failures))
    client.wait_for_workers(2, timeout=60)
    campaign = _campaign(tmp_path, "  grid:\n    Re: [1.0, 10.0, 100.0, 1000.0]\n")
    outcomes: list = []
    runner = threading.Thread(target=lambda: outcomes.append(run_campaign(campaign, client=client, stream=io.StringIO())))
    stop = threading.Event()
    try:
        runner.start()
        killed = _kill_a_busy_worker(client, stop)
        runner.join(timeout=120)
    finally:
        stop.set()
        client.run_on_scheduler(lambda dask_scheduler: setattr(dask_scheduler, "allowed_failures", 1))
    assert killed and not runner.is_alive() and outcomes
    statuses = outcomes[0].statuses()
    assert len(statuses) == 4 and set(statuses.values()) <= {"ok", "failed"}
    failed = [outcomes[0].entries[key] for key, status in statuses.items() if status == "failed"]
    if allowed_failures:
        assert failed == []
    else:
        # only the run that was running on the killed worker: the one queued behind it is run elsewhere
        assert len(failed) == 1 and "worker lost while running it" in failed[0]["reason"]
    collected = ekflow.open_campaign(tmp_path / "f")
    assert int((collected["status"] == "ok").sum()) == 4 - len(failed)
    client.wait_for_workers(2, timeout=60)
    # a rerun runs only the run that was lost, and every file is whole
    before = {path.name: path.stat().st_ino for path in (tmp_path / "f" / "runs").glob("*.nc")}
    again = run_campaign(campaign, client=client, stream=io.StringIO())
    assert sorted(again.computed) == sorted(entry["key"] for entry in failed) and again.exit_code() == 0
    after = {path.name: path.stat().st_ino for path in (tmp_path / "f" / "runs").glob("*.nc")}
    assert len(after) == 4 and {name: after[name] for name in before} == before
    for name in after:
        with ekflow.open_run(tmp_path / "f" / "runs" / name) as run:
            run.load()
