"""Campaign files: the one schema, and a one-line error naming the field for every bad one.

Every bad campaign must give exit 2, one line ``ekflow: error: FILE:LINE: FIELD: ...`` and
write nothing (no output folder), whether validated or run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ekflow.campaigns import expand_runs, load_campaign
from ekflow.cli import main

REPOSITORY = Path(__file__).resolve().parents[2]

BASE = """\
name: demo
scene: taylor_green
parameters: {nx: 12, t_end: 0.05}
sweep:
  grid:
    Re: [1.0, 10.0]
    scheme: [implicit1, implicit2]
  zip:
    h_per_dx: [0.75, 1.0]
    dt: [0.002, 0.001]
cluster: {workers: 2}
retries: 1
output: OUTPUT
"""

# (id, line replaced (text of the base), new text, line of the error, field named, words in it)
BAD = [
    ("unknown-key", "retries: 1", "retries: 1\ncolour: red", 13, "colour", "unknown key (did you mean 'cluster'?); allowed: name, scene"),
    ("unknown-scene", "scene: taylor_green", "scene: no_such_scene", 2, "scene", "unknown scene 'no_such_scene'; allowed:"),
    ("unknown-grid-parameter", "    Re: [1.0, 10.0]", "    zeta: [-1, -4]", 6, "sweep.grid.zeta", "unknown parameter 'zeta'"),
    ("unknown-fixed-parameter", "parameters: {nx: 12, t_end: 0.05}", "parameters: {nx: 12, colour: 1}", 3, "parameters.colour", "unknown parameter"),
    ("wrong-type-value", "    Re: [1.0, 10.0]", "    Re: [1.0, fast]", 6, "sweep.grid.Re[1]", "is not a number; allowed: float"),
    ("wrong-type-choice", "    scheme: [implicit1, implicit2]", "    scheme: [implicit1, 2]", 7, "sweep.grid.scheme[1]", "is not text"),
    ("wrong-type-retries", "retries: 1", "retries: two", 12, "retries", "not an integer"),
    ("not-a-list", "    Re: [1.0, 10.0]", "    Re: 1.0", 6, "sweep.grid.Re", "must be a list"),
    ("out-of-range-zip", "    h_per_dx: [0.75, 1.0]", "    h_per_dx: [0.75, 9.0]", 9, "sweep.zip.h_per_dx[1]", "out of range"),
    ("out-of-range-grid", "    Re: [1.0, 10.0]", "    Re: [0, 10.0]", 6, "sweep.grid.Re[0]", "out of range"),
    ("out-of-range-fixed", "parameters: {nx: 12, t_end: 0.05}", "parameters: {nx: 2, t_end: 0.05}", 3, "parameters.nx", "out of range"),
    ("out-of-range-workers", "cluster: {workers: 2}", "cluster: {workers: 0}", 11, "cluster.workers", "out of range"),
    ("empty-sweep", "  grid:\n    Re: [1.0, 10.0]\n    scheme: [implicit1, implicit2]\n  zip:\n    h_per_dx: [0.75, 1.0]\n    dt: [0.002, 0.001]", "  grid: {}", 4, "sweep", "empty"),
    ("empty-list", "    Re: [1.0, 10.0]", "    Re: []", 6, "sweep.grid.Re", "empty list"),
    ("repeated-value", "    Re: [1.0, 10.0]", "    Re: [1.0, 1]", 6, "sweep.grid.Re[1]", "given twice"),
    ("grid-and-zip", "    dt: [0.002, 0.001]", "    Re: [0.5, 2.0]", 10, "sweep.zip.Re", "also in sweep.grid"),
    ("fixed-and-sweep", "parameters: {nx: 12, t_end: 0.05}", "parameters: {nx: 12, t_end: 0.05, Re: 5}", 6, "sweep.grid.Re", "also fixed in parameters"),
    ("zip-unequal", "    dt: [0.002, 0.001]", "    dt: [0.002, 0.001, 0.0005]", 10, "sweep.zip.dt", "3 values, but sweep.zip.h_per_dx has 2"),
    ("name-separator", "name: demo", "name: a/b", 1, "name", "not a plain identifier"),
    ("name-dotdot", "name: demo", "name: ..", 1, "name", "not a plain identifier"),
    ("name-parent", "name: demo", "name: ../escape", 1, "name", "not a plain identifier"),
    ("python-tag", "name: demo", "name: !!python/object/apply:os.mkdir [MARKER]", 1, "name", "YAML tag 'tag:yaml.org,2002:python/object/apply:os.mkdir' is not allowed"),
    ("python-name-tag", "retries: 1", "retries: !!python/name:os.system", 12, "retries", "is not allowed"),
    ("duplicate-key", "retries: 1", "retries: 1\nretries: 2", 13, "retries", "given twice"),
    ("unknown-sweep-key", "  zip:", "  random:\n    nx: [1]\n  zip:", 8, "sweep.random", "unknown key; allowed: grid, zip"),
    ("unknown-cluster-key", "cluster: {workers: 2}", "cluster: {workers: 2, gpus: 1}", 11, "cluster.gpus", "unknown key"),
    ("slurm-missing-memory", "cluster: {workers: 2}", "cluster: {slurm: {cores: 4}}", 11, "cluster.slurm.memory", "missing"),
    ("address-and-workers", "cluster: {workers: 2}", "cluster: {address: 'tcp://h:8786', workers: 2}", 11, "cluster.workers", "not allowed"),
    ("timeout-negative", "retries: 1", "retries: 1\nrun_timeout: -5", 13, "run_timeout", "out of range"),
    ("output-mode-unknown", "retries: 1", "retries: 1\noutput_mode: nfs", 13, "output_mode", "'nfs' is not allowed; allowed: auto, shared, driver"),
    ("missing-scene", "scene: taylor_green\n", "", 1, "scene", "missing"),
]


def _write(tmp_path: Path, text: str) -> tuple[Path, Path]:
    output = tmp_path / "out"
    path = tmp_path / "demo.yaml"
    path.write_text(text.replace("OUTPUT", str(output)).replace("MARKER", str(tmp_path / "marker")))
    return path, output


def test_the_base_campaign_is_valid(tmp_path: Path) -> None:
    path, output = _write(tmp_path, BASE)
    campaign = load_campaign(path)
    assert campaign.grid == {"Re": (1.0, 10.0), "scheme": ("implicit1", "implicit2")}
    assert campaign.zip == {"h_per_dx": (0.75, 1.0), "dt": (0.002, 0.001)}
    assert campaign.parameters == {"nx": 12, "t_end": 0.05}
    assert campaign.cluster.kind == "local" and campaign.cluster.workers == 2
    assert campaign.output_mode == "auto"
    runs = expand_runs(campaign)
    assert len(runs) == 2 * 2 * 2
    assert runs[1].swept == {"Re": 1.0, "scheme": "implicit1", "h_per_dx": 1.0, "dt": 0.001}
    assert all(run.parameters["nx"] == 12 for run in runs)
    assert not output.exists()


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize(("case", "old", "new", "line", "field", "words"), BAD, ids=[case[0] for case in BAD])
def test_a_bad_campaign_is_one_line_naming_the_field_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture, command: str, case: str, old: str, new: str, line: int, field: str, words: str
) -> None:
    assert old in BASE, case
    path, output = _write(tmp_path, BASE.replace(old, new, 1))
    assert main([command, str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith(f"ekflow: error: {path}:{line}: {field}: "), captured.err
    assert words in captured.err
    assert not output.exists()
    assert not (tmp_path / "marker").exists()  # no YAML tag ever ran code


def test_invalid_yaml_names_the_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path, output = _write(tmp_path, BASE.replace("    Re: [1.0, 10.0]", "    Re: [1.0, 10.0"))
    assert main(["run", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"ekflow: error: {path}:") and "not valid YAML" in error and error.count("\n") == 1
    assert not output.exists()


def test_a_missing_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["validate", str(tmp_path / "absent.yaml")]) == 2
    error = capsys.readouterr().err
    assert "cannot read the campaign file" in error and error.count("\n") == 1


def test_validate_prints_the_expanded_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path, output = _write(tmp_path, BASE)
    assert main(["validate", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("campaign demo: scene taylor_green, 8 runs")
    assert len(lines) == 1 + 8
    assert "Re=10 scheme=implicit2 h_per_dx=1 dt=0.001" in lines[-1]
    assert not output.exists()


def test_typed_values_and_text_numbers_are_accepted(tmp_path: Path) -> None:
    # YAML 1.1 reads 1e3 as text; the scene's parameter turns it into the float it means
    path, _ = _write(tmp_path, BASE.replace("    Re: [1.0, 10.0]", "    Re: [1e3, 10]"))
    assert load_campaign(path).grid["Re"] == (1000.0, 10.0)


def test_slurm_and_address_clusters_parse(tmp_path: Path) -> None:
    slurm = 'cluster: {slurm: {cores: 16, memory: "64GiB", jobs: 4, walltime: "02:00:00"}, threads_per_worker: 2}'
    path, _ = _write(tmp_path, BASE.replace("cluster: {workers: 2}", slurm))
    cluster = load_campaign(path).cluster
    assert cluster.kind == "slurm" and cluster.threads_per_worker == 2
    assert cluster.slurm == {"cores": 16, "memory": "64GiB", "jobs": 4, "walltime": "02:00:00"}
    path, _ = _write(tmp_path, BASE.replace("cluster: {workers: 2}", 'cluster: {address: "tcp://host:8786"}'))
    assert load_campaign(path).cluster.address == "tcp://host:8786"


def test_the_quickstart_campaign_is_valid() -> None:
    campaign = load_campaign(REPOSITORY / "campaigns" / "quickstart.yaml")
    runs = expand_runs(campaign)
    assert campaign.name == "quickstart"
    assert {"Re", "scheme"} <= set(campaign.grid)
    assert len(runs) >= 8 and len({run.key for run in runs}) == len(runs)
