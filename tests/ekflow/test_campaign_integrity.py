"""Run files, campaign.nc and the manifest can be damaged: detected, reported, recomputed, rebuilt."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import pytest
import xarray as xr

import ekflow.campaigns.collect as collect_module
from ekflow.campaigns import load_campaign, run_campaign
from ekflow.campaigns.store import Layout, read_manifest
from ekflow.campaigns.errors import CampaignError
from ekflow.cli import main


def _campaign(tmp_path: Path, values: str = "[1.0, 10.0, 100.0]"):
    path = tmp_path / "i.yaml"
    path.write_text(
        f"name: i\nscene: taylor_green\nparameters: {{nx: 8, t_end: 0.01}}\nsweep: {{grid: {{Re: {values}}}}}\n"
        f"output: {tmp_path / 'i'}\n"
    )
    return load_campaign(path)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_a_truncated_run_file_is_reported_by_status_and_collect_and_recomputed_by_run(
    client, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    campaign = _campaign(tmp_path)
    run_campaign(campaign, client=client, stream=io.StringIO())
    folder = tmp_path / "i"
    files = sorted((folder / "runs").glob("*.nc"))
    assert len(files) == 3
    damaged = files[1]
    _truncate(damaged)
    capsys.readouterr()

    assert main(["status", str(folder)]) == 1
    out = capsys.readouterr().out
    assert "1 corrupt" in out and f"runs/{damaged.name} is corrupt" in out

    assert main(["collect", str(folder)]) == 1
    captured = capsys.readouterr()
    assert "1 pending" in captured.out and captured.err.count("\n") == 1 and "corrupt" in captured.err
    with xr.open_dataset(folder / "campaign.nc") as collected:
        statuses = dict(zip(collected["key"].values, collected["status"].values))
        assert statuses[damaged.stem] == "pending" and list(statuses.values()).count("ok") == 2

    stream = io.StringIO()
    again = run_campaign(campaign, client=client, stream=stream)
    assert again.computed == [damaged.stem] and len(again.skipped) == 2 and again.exit_code() == 0
    assert "is corrupt" in stream.getvalue() and "running it again" in stream.getvalue()
    with xr.open_dataset(damaged) as run:
        assert run.attrs["status"] == "ok"
    assert main(["status", str(folder)]) == 0
    assert "3 ok" in capsys.readouterr().out


def test_a_run_file_changed_at_the_same_size_fails_its_checksum(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, "[1.0]")
    run_campaign(campaign, client=client, stream=io.StringIO())
    path = next((tmp_path / "i" / "runs").glob("*.nc"))
    data = bytearray(path.read_bytes())
    data[-100] ^= 0xFF  # one flipped byte near the end: the file may still open
    path.write_bytes(bytes(data))
    again = run_campaign(campaign, client=client, stream=io.StringIO())
    assert again.computed == [path.stem]


def test_a_truncated_campaign_nc_is_repaired_by_run(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, "[1.0, 10.0]")
    run_campaign(campaign, client=client, stream=io.StringIO())
    collected = tmp_path / "i" / "campaign.nc"
    _truncate(collected)
    stream = io.StringIO()
    again = run_campaign(campaign, client=client, stream=stream)
    assert again.computed == [] and f"wrote {collected}" in stream.getvalue()
    with xr.open_dataset(collected) as dataset:
        assert list(dataset["status"].values) == ["ok", "ok"]
    # intact and current: a rerun leaves it alone, and says so
    stream = io.StringIO()
    run_campaign(campaign, client=client, stream=stream)
    assert "is up to date" in stream.getvalue()


def test_the_manifest_is_rebuilt_from_the_run_files(client, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    campaign = _campaign(tmp_path, "[1.0, 10.0]")
    run_campaign(campaign, client=client, stream=io.StringIO())
    layout = Layout(tmp_path / "i")
    layout.manifest.unlink()
    assert main(["status", str(layout.root)]) == 0
    assert "2 ok" in capsys.readouterr().out
    assert main(["collect", str(layout.root)]) == 0
    manifest = read_manifest(layout)
    assert [entry["status"] for entry in manifest["runs"]] == ["ok", "ok"]
    assert all(len(entry["sha256"]) == 64 and entry["size"] > 0 for entry in manifest["runs"])


def test_a_manifest_of_the_wrong_shape_is_one_line_and_rebuilt(client, tmp_path: Path, capsys) -> None:
    campaign = _campaign(tmp_path, "[1.0]")
    run_campaign(campaign, client=client, stream=io.StringIO())
    layout = Layout(tmp_path / "i")
    for wrong in ([1, 2], {"runs": {"a": 1}}, {"runs": [{"key": 3}]}):
        layout.manifest.write_text(json.dumps(wrong))
        with pytest.raises(CampaignError, match="not a campaign manifest"):
            read_manifest(layout)
        assert main(["status", str(layout.root)]) == 0
        assert "1 ok" in capsys.readouterr().out
        stream = io.StringIO()
        outcome = run_campaign(campaign, client=client, stream=stream)
        assert outcome.computed == [] and "rebuilding it from the run files" in stream.getvalue()
        assert read_manifest(layout)["runs"][0]["status"] == "ok"


def test_campaign_nc_and_the_manifest_are_written_once_per_invocation_not_per_run(
    client, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    writes: list[int] = []
    original = collect_module.write_results
    monkeypatch.setattr(collect_module, "write_results", lambda *a, **k: writes.append(1) or original(*a, **k))
    import ekflow.campaigns.execute as execute_module

    monkeypatch.setattr(execute_module, "write_results", collect_module.write_results)
    campaign = _campaign(tmp_path, "[1.0, 2.0, 3.0, 4.0]")
    outcome = run_campaign(campaign, client=client, stream=io.StringIO())
    assert len(outcome.computed) == 4 and len(writes) == 1
    # the journal had one line per run, and is emptied once the manifest holds them
    assert not Layout(tmp_path / "i").journal.exists()


def test_a_killed_driver_leaves_a_journal_line_per_ended_run(client, tmp_path: Path) -> None:
    from ekflow.campaigns.records import read_journal

    campaign = _campaign(tmp_path, "[1.0, 2.0]")
    layout = Layout(tmp_path / "i")
    run_campaign(campaign, client=client, stream=io.StringIO())
    manifest = read_manifest(layout)
    # as if the driver died before writing the manifest: the journal and a torn last line
    layout.manifest.unlink()
    lines = [json.dumps(entry) for entry in manifest["runs"]]
    layout.journal.write_text("\n".join(lines) + "\n" + lines[0][: len(lines[0]) // 2])
    assert set(read_journal(layout)) == {entry["key"] for entry in manifest["runs"]}
    again = run_campaign(campaign, client=client, stream=io.StringIO())
    assert again.computed == [] and len(again.skipped) == 2 and not layout.journal.exists()


def test_every_atomic_write_is_fsynced_before_its_rename(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ekflow.storage import write_atomically

    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda descriptor: events.append("fsync") or real_fsync(descriptor))
    monkeypatch.setattr(os, "replace", lambda *a: events.append("replace") or real_replace(*a))
    write_atomically(tmp_path / "a.txt", lambda temporary: temporary.write_text("x"))
    assert events[:2] == ["fsync", "replace"] and events.count("fsync") == 2  # the file, then its folder
    assert (tmp_path / "a.txt").read_text() == "x"


def test_journal_lines_are_flushed_at_once_and_fsynced_together(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A burst of run ends (a task of tiny runs) costs one fsync, not one each; every line is in the file at once."""
    import ekflow.campaigns.records as records

    synced: list[int] = []
    monkeypatch.setattr(records.os, "fsync", synced.append)
    # the journal's own clock: patching time.monotonic would also feed any other thread of the process
    clock = iter([100.0, 100.05, 100.1, 100.15, 100.3, 100.31, 100.32])
    layout = Layout(tmp_path / "j")
    layout.root.mkdir()
    journal = records.Journal(layout, clock=lambda: next(clock))
    for index in range(4):  # at 100.0 (fsynced), then 0.05, 0.1, 0.15 s later: within JOURNAL_SYNC_SECONDS
        journal.append({"key": f"k{index}", "status": "ok"})
        assert len(layout.journal.read_text().splitlines()) == index + 1  # flushed: a SIGKILL keeps it
    assert len(synced) == 1
    journal.append({"key": "k4", "status": "ok"})  # 0.3 s after the last fsync
    assert len(synced) == 2
    journal.append({"key": "k5", "status": "ok"})
    assert len(synced) == 2
    journal.close()  # the last line fsynced before the journal closes
    assert len(synced) == 3 and set(records.read_journal(layout)) == {f"k{index}" for index in range(6)}
