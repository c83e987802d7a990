"""Running campaigns on a 2-worker local cluster: results, reruns, failure isolation, the CLI."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest
import xarray as xr
import yaml

import ekflow
from ekflow.campaigns import load_campaign, run_campaign
from ekflow.campaigns.store import Layout, read_manifest
from ekflow.cli import main

REPOSITORY = Path(__file__).resolve().parents[2]


def _campaign(tmp_path: Path, sweep: str, parameters: str = "{nx: 10, t_end: 0.02}", name: str = "c"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        f"name: {name}\nscene: taylor_green\nparameters: {parameters}\nsweep:\n{sweep}output: {tmp_path / name}\n"
    )
    return load_campaign(path)


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {path.name: (path.stat().st_ino, path.stat().st_mtime_ns) for path in sorted((folder / "runs").glob("*.nc"))}


def test_workers_have_one_numba_thread_each(client) -> None:
    def threads() -> tuple[str | None, int]:
        import numba

        return os.environ.get("NUMBA_NUM_THREADS"), numba.config.NUMBA_NUM_THREADS

    assert set(client.run(threads).values()) == {("1", 1)}


def test_a_campaign_writes_runs_and_campaign_nc_and_a_rerun_skips_them(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, "  grid:\n    Re: [1.0, 10.0]\n    scheme: [implicit1, implicit2]\n")
    outcome = run_campaign(campaign, client=client, stream=io.StringIO())
    assert outcome.exit_code() == 0 and len(outcome.computed) == 4 and outcome.skipped == []
    folder = tmp_path / "c"
    with xr.open_dataset(folder / "campaign.nc") as collected:
        assert collected["status"].dims == ("Re", "scheme")
        assert list(collected["Re"].values) == [1.0, 10.0]
        assert list(collected["scheme"].values) == ["implicit1", "implicit2"]
        assert set(collected["status"].values.ravel()) == {"ok"}
        assert (collected["n_steps"] >= 1).all() and "velocity_l2_error" in collected
        assert collected.attrs["runs_ok"] == 4 and collected.attrs["solver_version"]
    assert (folder / "campaign.yaml").read_text() == campaign.text
    assert [entry["status"] for entry in read_manifest(Layout(folder))["runs"]] == ["ok"] * 4
    opened = ekflow.open_campaign(folder)
    path = opened["path"].sel(Re=10.0, scheme="implicit2").item()
    with ekflow.open_run(path) as run:
        assert run.attrs["status"] == "ok" and "u" in run
    before = _files(folder)
    assert len(before) == 4

    again = run_campaign(campaign, client=client, stream=io.StringIO())
    assert again.computed == [] and len(again.skipped) == 4 and again.exit_code() == 0
    assert _files(folder) == before  # not one run file was written again

    forced = run_campaign(campaign, force=True, client=client, stream=io.StringIO())
    assert len(forced.computed) == 4 and forced.skipped == []
    after = _files(folder)
    assert after.keys() == before.keys()
    assert all(after[name][0] != before[name][0] for name in before)  # each file replaced


def test_diverged_runs_are_recorded_and_the_others_finish(client, tmp_path: Path) -> None:
    # h = 0.75/20; the explicit viscous limit is 0.1 h^2 Re: a hundred times it diverges
    dt = 100 * 0.1 * (0.75 / 20) ** 2 * 0.01
    campaign = _campaign(
        tmp_path,
        "  grid:\n    scheme: [explicit, implicit1]\n",
        parameters=f"{{nx: 20, Re: 0.01, dt: {dt!r}, t_end: {20 * dt!r}}}",
    )
    stream = io.StringIO()
    outcome = run_campaign(campaign, client=client, stream=stream)
    assert outcome.exit_code() == 3
    collected = ekflow.open_campaign(tmp_path / "c")
    explicit, implicit = collected.sel(scheme="explicit"), collected.sel(scheme="implicit1")
    assert explicit["status"].item() == "diverged" and implicit["status"].item() == "ok"
    assert 1 <= int(explicit["failed_step"]) <= 20 and explicit["reason"].item()
    assert int(implicit["failed_step"]) == -1
    entries = {entry["swept"]["scheme"]: entry for entry in read_manifest(Layout(tmp_path / "c"))["runs"]}
    assert entries["explicit"]["failed_step"] == int(explicit["failed_step"])
    summary = stream.getvalue()
    assert "diverged       1" in summary and "ok             1" in summary
    assert f"diverged at step {int(explicit['failed_step'])}" in summary


def test_a_zipped_sweep_has_a_run_dimension(client, tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, "  grid:\n    Re: [1.0, 10.0]\n  zip:\n    nx: [8, 12]\n    dt: [0.01, 0.005]\n", "{t_end: 0.02}")
    run_campaign(campaign, client=client, stream=io.StringIO())
    collected = ekflow.open_campaign(tmp_path / "c")
    assert collected["status"].dims == ("Re", "run")
    assert list(collected["nx"].values) == [8, 12] and collected["nx"].dims == ("run",)
    # the dt diagnostic is the zipped dt of every run: the coordinate holds it, nothing is renamed
    assert list(collected["dt"].values) == [0.01, 0.005]
    assert "dt_diagnostic" not in collected
    assert int(collected["n_particles"].sel(Re=10.0, run=1)) == 144


def test_the_cli_runs_the_quickstart_campaign_shrunk(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = yaml.safe_load((REPOSITORY / "campaigns" / "quickstart.yaml").read_text())
    # same file, tiny runs: a few steps on a coarse lattice
    data["parameters"] = {**data.get("parameters", {}), "t_end": 0.02}
    data["sweep"]["zip"] = {"nx": [16, 20], "dt": [0.01, 0.005]}
    data["output"] = str(tmp_path / "quick")
    path = tmp_path / "quickstart.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path)]) == 0
    out = capsys.readouterr().out
    assert "dashboard: http" in out and "skipped" in out
    with xr.open_dataset(tmp_path / "quick" / "campaign.nc") as collected:
        assert set(collected["status"].values.ravel()) == {"ok"}
    assert main(["status", str(tmp_path / "quick")]) == 0
    assert "not running" in capsys.readouterr().out
    assert main(["collect", str(tmp_path / "quick")]) == 0
    assert "0 pending" in capsys.readouterr().out
