"""The campaign lock file: refused while held (here or on another host), taken over when stale."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ekflow.campaigns.lock import STALE_AFTER, CampaignLock, lock_holder, read_record
from ekflow.cli import main

CAMPAIGN = "name: locked\nscene: taylor_green\nparameters: {{nx: 8, t_end: 0.01}}\nsweep: {{grid: {{Re: [1.0]}}}}\noutput: {output}\n"
OTHER_HOST = "node-b.cluster.example"
REPOSITORY = Path(__file__).resolve().parents[2]


def _campaign(tmp_path: Path) -> tuple[Path, Path]:
    output = tmp_path / "out"
    path = tmp_path / "locked.yaml"
    path.write_text(CAMPAIGN.format(output=output))
    return path, output


def _other_host_lock(lock: Path, heartbeat_age: float) -> None:
    lock.parent.mkdir(parents=True, exist_ok=True)
    lock.write_text(json.dumps({"pid": 4242, "host": OTHER_HOST, "token": "f" * 32, "started": "2026-01-01T00:00:00Z"}))
    then = time.time() - heartbeat_age
    os.utime(lock, (then, then))


def test_a_second_ekflow_run_from_another_process_is_refused(tmp_path: Path) -> None:
    output = tmp_path / "out"
    path = tmp_path / "long.yaml"  # one run of 10^4 steps: it is still going when the second comes
    path.write_text(
        "name: long\nscene: taylor_green\nparameters: {nx: 16, dt: 0.001, t_end: 10.0}\nsweep: {grid: {Re: [1.0]}}\n"
        f"cluster: {{workers: 1}}\noutput: {output}\n"
    )
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    command = [sys.executable, "-m", "ekflow.cli", "run", str(path)]
    first = subprocess.Popen(command, env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while (read_record(output / ".lock")[0] or {}).get("pid") != first.pid and time.monotonic() < deadline:
            time.sleep(0.05)
        assert lock_holder(output / ".lock") == f"pid {first.pid} on host {socket.gethostname()}"
        second = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=120)
        assert first.poll() is None, "the first 'ekflow run' must still hold the folder"
    finally:
        first.kill()
        first.wait(timeout=30)
    assert second.returncode == 2, second.stdout + second.stderr
    assert second.stderr.count("\n") == 1, second.stderr
    assert (
        f"ekflow: error: {output}: another 'ekflow run' is using this output (pid {first.pid} on host {socket.gethostname()}, "
        "heartbeat " in second.stderr
    ), second.stderr
    assert second.stdout == ""


def test_a_lock_held_on_another_host_is_refused_while_it_beats(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path, output = _campaign(tmp_path)
    _other_host_lock(output / ".lock", heartbeat_age=5.0)
    assert lock_holder(output / ".lock") == f"pid 4242 on host {OTHER_HOST}"
    assert main(["run", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert f"(pid 4242 on host {OTHER_HOST}, heartbeat 5 s ago)" in error
    assert json.loads((output / ".lock").read_text())["host"] == OTHER_HOST  # left as it was


def test_a_stale_lock_of_another_host_is_taken_over_after_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path, output = _campaign(tmp_path)
    _other_host_lock(output / ".lock", heartbeat_age=STALE_AFTER + 30)
    assert lock_holder(output / ".lock") is None
    assert main(["run", str(path)]) == 0
    captured = capsys.readouterr()
    notices = [line for line in captured.err.splitlines() if "stale lock" in line]
    assert notices == [
        f"ekflow: taking over the stale lock {output / '.lock'} of pid 4242 on host {OTHER_HOST}: no heartbeat for {STALE_AFTER + 30:.0f} s"
    ]
    assert (output / "runs").is_dir() and len(list((output / "runs").glob("*.nc"))) == 1
    assert not (output / ".lock").exists()  # released at the end
    assert [item.name for item in output.iterdir() if item.name.startswith(".lock")] == []


def test_the_holder_beats_and_notices_a_takeover(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    lock_path = tmp_path / ".lock"
    with CampaignLock(lock_path, heartbeat=0.05) as lock:
        record, _ = read_record(lock_path)
        assert record["pid"] == os.getpid() and record["token"] == lock.token
        old = time.time() - 30
        os.utime(lock_path, (old, old))
        deadline = time.monotonic() + 10
        while read_record(lock_path)[1] > 10 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert read_record(lock_path)[1] < 10, "the heartbeat refreshes the lock's time"
        # a process that judged it stale and took it over: the holder says so, once
        _other_host_lock(lock_path, heartbeat_age=0.0)
        while lock.lost is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert lock.lost == f"taken over by pid 4242 on host {OTHER_HOST}"
    assert json.loads(lock_path.read_text())["host"] == OTHER_HOST  # not removed: not ours
    warning = capsys.readouterr().err
    assert warning.count("\n") == 1 and "another 'ekflow run' may write this output" in warning


def test_three_takers_of_one_stale_lock_leave_one_holder(tmp_path: Path) -> None:
    lock_path = tmp_path / "out" / ".lock"
    release = tmp_path / "release"
    _other_host_lock(lock_path, heartbeat_age=STALE_AFTER + 30)
    # each taker waits for the same moment, then tries; a holder keeps the lock until released
    script = (
        "import sys, time\nfrom pathlib import Path\nfrom ekflow.campaigns.lock import CampaignLock\n"
        "from ekflow.campaigns.errors import CampaignBusyError\n"
        "time.sleep(max(0.0, float(sys.argv[1]) - time.time()))\n"
        f"try:\n    with CampaignLock({str(lock_path)!r}):\n        print('held', flush=True)\n"
        f"        while not Path({str(release)!r}).exists():\n            time.sleep(0.02)\n"
        "except CampaignBusyError:\n    print('busy', flush=True)\n"
    )
    start = str(time.time() + 4.0)
    takers = [subprocess.Popen([sys.executable, "-c", script, start], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(3)]
    try:
        outcomes = [taker.stdout.readline().strip() for taker in takers]  # all three tried
        assert sorted(outcomes) == ["busy", "busy", "held"], outcomes
    finally:
        release.touch()
        for taker in takers:
            taker.communicate(timeout=60)
    assert not lock_path.exists()


def test_an_empty_lock_file_of_an_older_ekflow_is_taken_over(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    lock_path = tmp_path / ".lock"
    lock_path.write_text("")  # what the flock-based ekflow left when it released its lock
    old = time.time() - 10
    os.utime(lock_path, (old, old))
    assert lock_holder(lock_path) is None
    with CampaignLock(lock_path):
        assert lock_holder(lock_path) == f"pid {os.getpid()} on host {socket.gethostname()}"
    assert capsys.readouterr().err == f"ekflow: taking over the stale lock {lock_path} of no process: it is empty (an older ekflow's, released)\n"
