"""The campaign command line: overrides, range sweeps, every YAML error at once, --only, --failed, status --runs."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

import ekflow
import ekflow.campaigns
from ekflow.campaigns import load_campaign, run_campaign
from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.overrides import override_values
from ekflow.cli import main

# h = 0.75/10; the explicit viscous limit is 0.1 h^2 Re: a hundred times it diverges
DT = 100 * 0.1 * (0.75 / 10) ** 2 * 0.01


def _write(tmp_path: Path) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(
        f"name: c\nscene: taylor_green\nparameters: {{nx: 10, Re: 0.01, dt: {DT!r}, t_end: {20 * DT!r}}}\n"
        f"sweep:\n  grid:\n    scheme: [explicit, implicit1]\noutput: {tmp_path / 'out'}\n"
    )
    return path


@pytest.fixture
def cli_client(client, monkeypatch):
    """``ekflow run`` as typed, on the module's cluster instead of one of its own."""
    monkeypatch.setattr(ekflow.campaigns, "run_campaign", functools.partial(run_campaign, client=client))
    return client


def test_overrides_fix_sweep_and_range(tmp_path: Path) -> None:
    path = _write(tmp_path)
    campaign = load_campaign(path, overrides=["t_end=0.5", "Re=range(1,4)", "nx=8,12", "cluster.workers=1", "retries=0"])
    assert campaign.parameters["t_end"] == 0.5 and campaign.grid["Re"] == (1.0, 2.0, 3.0) and campaign.grid["nx"] == (8, 12)
    assert "nx" not in campaign.parameters and campaign.cluster.workers == 1 and campaign.retries == 0
    assert "with overrides: t_end=0.5" in campaign.text  # the output folder keeps the file as run
    fixed = load_campaign(path, overrides=["scheme=implicit2", "Re=1,10"])
    assert fixed.parameters["scheme"] == "implicit2" and "scheme" not in fixed.grid
    assert override_values("range(0.5,1.01,0.25)", "x") == [0.5, 0.75, 1.0]
    assert override_values("range(-4,1,2)", "x") == [-4, -2, 0]
    for bad, words in (("Re=range(3,1)", "the range is empty"), ("Re", "is not KEY=VALUE"), ("Re=range(a)", "'a' is not a number")):
        with pytest.raises(CampaignError, match=words):
            load_campaign(path, overrides=[bad])


def test_every_yaml_error_is_reported_at_once(tmp_path: Path, capsys) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nscene: taylor_green\nparamters: {nx: 12}\nsweep:\n  grid: {Re: [1.0, fast], schme: [implicit1]}\nretries: -1\n")
    assert main(["validate", str(path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and all(line.startswith(f"ekflow: error: {path}:") for line in lines)
    assert "3: paramters: unknown key (did you mean 'parameters'?)" in lines[0]
    assert "sweep.grid.Re[1]" in lines[1] and "(did you mean 'scheme'?)" in lines[2] and "6: retries" in lines[3]
    assert not (tmp_path / "results").exists()


def test_status_runs_only_and_failed(cli_client, tmp_path: Path, capsys) -> None:
    path = _write(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path)]) == 3  # explicit diverges, implicit1 is ok
    capsys.readouterr()
    assert main(["status", str(out), "--runs"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "campaign c: 2 of 2 runs" and "scheme" in table[1] and "status" in table[1]
    assert any("explicit" in line and "diverged" in line for line in table[2:])
    assert main(["status", str(out), "--status", "ok"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0] == "campaign c: 1 of 2 runs" and "implicit1" in rows[2] and "ok" in rows[2]
    assert main(["status", str(out), "--status", "okay"]) == 2
    assert "(did you mean 'ok'?)" in capsys.readouterr().err

    before = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.nc")}
    collected = ekflow.open_campaign(out)
    explicit = Path(collected["path"].sel(scheme="explicit").item()).name
    assert main(["run", str(path), "--failed"]) == 3  # the diverged run again, and only it
    after = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.nc")}
    assert [name for name in before if after[name] != before[name]] == [explicit]

    assert main(["run", str(path), "--only", "scheme=implicit1", "--force"]) == 0  # exit of the selected run
    again = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.nc")}
    assert [name for name in after if again[name] != after[name]] == [name for name in after if name != explicit]
    assert main(["run", str(path), "--only", "scheme=implicit3"]) == 2
    assert "(did you mean 'implicit2'?)" in capsys.readouterr().err
    assert main(["run", str(path), "--only", "nx=12"]) == 2
    assert "no run of the campaign has nx=12" in capsys.readouterr().err
