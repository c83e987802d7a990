"""The output folder: lock, atomic manifest, what counts as done, provenance."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ekflow.campaigns import CampaignBusyError
from ekflow.campaigns.records import inspect_folder
from ekflow.campaigns.store import (
    FolderLock,
    Layout,
    lock_holder,
    provenance_record,
    read_manifest,
    remove_stale_temporaries,
    write_json_atomically,
)
from ekflow.cli import main
from ekflow.scenes import run_scene
from ekflow.storage import write_netcdf_atomically

CAMPAIGN = "name: busy\nscene: taylor_green\nparameters: {{nx: 8, t_end: 0.01}}\nsweep: {{grid: {{Re: [1.0]}}}}\noutput: {output}\n"


def test_a_second_run_on_a_locked_folder_is_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    output = tmp_path / "out"
    path = tmp_path / "busy.yaml"
    path.write_text(CAMPAIGN.format(output=output))
    with FolderLock(Layout(output)):
        assert lock_holder(Layout(output)) == f"pid {os.getpid()} on host {socket.gethostname()}"
        assert main(["run", str(path)]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1
        assert f"another 'ekflow run' is using this output (pid {os.getpid()} on host {socket.gethostname()}," in error
        assert not (output / "runs").exists() and not (output / "manifest.json").exists()
        with pytest.raises(CampaignBusyError):
            FolderLock(Layout(output)).__enter__()
    assert lock_holder(Layout(output)) is None


def test_the_lock_of_a_killed_process_is_taken_over_after_a_notice(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    layout = Layout(tmp_path / "out")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom ekflow.campaigns.store import FolderLock, Layout\n"
            f"with FolderLock(Layout({str(layout.root)!r})):\n    print('held', flush=True)\n    time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        assert lock_holder(layout) == f"pid {holder.pid} on host {socket.gethostname()}"
        holder.kill()  # SIGKILL: no cleanup code runs, the lock file stays
        holder.wait(timeout=10)
        assert layout.lock.is_file() and lock_holder(layout) is None
        with FolderLock(layout):
            assert lock_holder(layout) == f"pid {os.getpid()} on host {socket.gethostname()}"
        notice = capsys.readouterr().err
        assert notice.count("\n") == 1
        assert f"taking over the stale lock {layout.lock} of pid {holder.pid} on host {socket.gethostname()}: its process is gone" in notice
        assert not layout.lock.exists()
    finally:
        holder.kill()
        holder.wait(timeout=10)


def test_json_is_written_atomically_and_standard(tmp_path: Path) -> None:
    path = tmp_path / "manifest.json"
    write_json_atomically(path, {"runs": [{"value": float("nan"), "inf": float("inf")}]})
    assert json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(name)) == {
        "runs": [{"value": None, "inf": None}]
    }
    assert [item.name for item in tmp_path.iterdir()] == ["manifest.json"]


def test_a_run_file_is_done_and_a_stale_fragment_is_removed(tmp_path: Path) -> None:
    layout = Layout(tmp_path)
    dataset, _ = run_scene("taylor_green", {"nx": 8, "t_end": 0.01})
    write_netcdf_atomically(dataset, layout.run_file("aaaa"))
    fragment = layout.runs / ".bbbb.nc.x1.tmp"
    fragment.write_bytes(b"half a file")
    # no manifest (the campaign process was killed): the file itself is read, and checksummed
    done = inspect_folder(layout, ["aaaa", "bbbb"], {}).finished
    assert list(done) == ["aaaa"]
    assert done["aaaa"]["status"] == "ok" and done["aaaa"]["path"] == "runs/aaaa.nc"
    assert done["aaaa"]["diagnostics"]["n_steps"] >= 1 and len(done["aaaa"]["sha256"]) == 64
    assert remove_stale_temporaries(layout) == 1 and not fragment.exists()
    # a manifest entry without its file is not done: its file is reported missing
    state = inspect_folder(layout, ["cccc"], {"cccc": {"key": "cccc", "status": "ok", "file_written": True}})
    assert state.finished == {} and state.problems == {"cccc": "runs/cccc.nc is missing"}
    assert read_manifest(layout) is None


def test_provenance_names_versions_commit_and_host() -> None:
    record = provenance_record("ekflow run x.yaml", "x.yaml")
    assert record["solver_version"] and record["git_commit"] and record["host"]
    assert record["packages"]["dask"] != "not installed" and record["packages"]["xarray"] != "not installed"
    assert record["command"] == "ekflow run x.yaml"
    assert time.strptime(record["started"], "%Y-%m-%dT%H:%M:%SZ")


def test_status_of_a_folder_that_is_not_a_campaign_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["status", str(tmp_path)]) == 2
    assert main(["collect", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 2 and "not a campaign folder" in error
