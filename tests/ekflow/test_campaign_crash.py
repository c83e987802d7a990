"""``ekflow run`` SIGKILLed half-way, then run again: nothing lost, nothing computed twice."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import xarray as xr

import ekflow
from ekflow.campaigns.store import Layout, read_manifest

REPOSITORY = Path(__file__).resolve().parents[2]
RUNS = 8

CAMPAIGN = """\
name: crash
scene: taylor_green
parameters: {{nx: 32, t_end: 3.0, scheme: implicit2}}
sweep:
  grid:
    Re: [10, 20, 30, 40, 50, 60, 70, 80]
cluster: {{workers: 2, threads_per_worker: 1}}
output: {output}
"""


def _ekflow(*arguments: str, **options) -> subprocess.Popen:
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-m", "ekflow.cli", *arguments], env=environment, text=True, **options
    )


def _run_files(output: Path) -> dict[str, tuple[int, int]]:
    return {path.name: (path.stat().st_ino, path.stat().st_mtime_ns) for path in (output / "runs").glob("*.nc")}


def test_a_killed_campaign_resumes_without_losing_or_recomputing_runs(tmp_path: Path) -> None:
    output = tmp_path / "out"
    path = tmp_path / "crash.yaml"
    path.write_text(CAMPAIGN.format(output=output))
    first = _ekflow("run", str(path), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(_run_files(output)) < 2 and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.05)
        children = psutil.Process(first.pid).children(recursive=True)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        first.kill()
    # the workers die with the campaign process rather than run on, orphaned
    _, alive = psutil.wait_procs(children, timeout=30)
    assert alive == []
    before = _run_files(output)
    assert 2 <= len(before) < RUNS, "the kill must land half-way for this test to mean anything"
    for name in before:
        with ekflow.open_run(output / "runs" / name) as run:
            assert run.attrs["status"] == "ok"

    second = _ekflow("run", str(path), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = second.communicate(timeout=300)
    assert second.returncode == 0, err
    after = _run_files(output)
    assert len(after) == RUNS
    assert {name: after[name] for name in before} == before  # not one finished run recomputed
    assert re.search(rf"^\s+skipped\s+{len(before)}\s", out, re.MULTILINE), out
    assert f"[{RUNS - len(before)}/{RUNS - len(before)}]" in out  # the rerun ran only the rest
    assert [name for name in (output / "runs").iterdir() if name.suffix != ".nc"] == []  # no fragments left
    manifest = read_manifest(Layout(output))
    assert [entry["status"] for entry in manifest["runs"]] == ["ok"] * RUNS
    with xr.open_dataset(output / "campaign.nc") as collected:
        assert list(collected["status"].values) == ["ok"] * RUNS
        assert set(collected["path"].values) == {f"runs/{name}" for name in after}
