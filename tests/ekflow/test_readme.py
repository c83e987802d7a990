"""The README: under 200 lines, the two commands as CI runs them, and its tour run as written."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import xarray as xr

import ekflow

REPOSITORY = Path(__file__).resolve().parents[2]
README = (REPOSITORY / "README.md").read_text()
#: Added to the tour's ``ekflow run``, so that the 24 runs take seconds.
SHORT_RUN = ["t_end=0.02"]


def _tour() -> list[list[str]]:
    block = re.search(r"<!-- tour -->\n```bash\n(?P<body>.*?)```\n<!-- /tour -->", README, re.S)
    assert block, "the README's tour block is missing"
    commands = []
    for line in block.group("body").splitlines():
        words = shlex.split(line, comments=True)
        if words:
            commands.append(words)
    return commands


def test_the_readme_is_short_and_its_two_commands_are_what_ci_runs() -> None:
    assert len(README.splitlines()) < 200
    ci = (REPOSITORY / ".ci" / "run").read_text()
    assert '.venv/bin/python -m pip install -e ".[test]"' in ci and ".venv/bin/python -m pytest -q" in ci
    assert ".venv/bin/python -m compileall -q ekflow solver" in ci
    install = 'python3 -m venv .venv && .venv/bin/python -m pip install -e ".[test]" && .venv/bin/python -m compileall -q ekflow solver'
    assert f"{install} && .venv/bin/python -m pytest -q" in README
    assert f"{install} && .venv/bin/ekflow run campaigns/quickstart.yaml" in README
    assert (REPOSITORY / "campaigns" / "quickstart.yaml").is_file()
    for link in re.findall(r"\]\((docs/[^)#]+)\)", README):
        assert (REPOSITORY / link).is_file(), link


def test_the_tour_runs_as_written(tmp_path: Path) -> None:
    (tmp_path / "campaigns").mkdir()
    shutil.copy(REPOSITORY / "campaigns" / "quickstart.yaml", tmp_path / "campaigns" / "quickstart.yaml")
    tour = _tour()
    assert [words[1] for words in tour] == ["scenes", "scene", "plot", "export", "validate", "run", "status", "report"]
    for words in tour:
        assert words[0] == "ekflow"
        arguments = words[1:] + (SHORT_RUN if words[1] == "run" else [])
        done = subprocess.run([sys.executable, "-m", "ekflow.cli", *arguments], cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, (words, done.stdout[-2000:], done.stderr[-2000:])
    for name in ("ek_corners.nc", "ek_corners.png", "ek_corners.vtu", "results/quickstart/campaign.nc", "results/quickstart_report/report.md"):
        assert (tmp_path / name).is_file(), name
    with xr.open_dataset(tmp_path / "ek_corners.nc") as run:
        assert run.attrs["status"] == "ok" and '"zeta": -4.0' in run.attrs["parameters"]
    campaign = ekflow.open_campaign(tmp_path / "results" / "quickstart")
    assert int(campaign.attrs["runs_ok"]) == 24
    # the README's Python lines
    campaign["flow_rate"].sel(Re=0.02, scheme="implicit2").plot.line(x="zeta", hue="run")
    with ekflow.open_run(campaign["path"].sel(zeta=-4, Re=0.02, scheme="implicit2", run=1).item()) as run:
        assert run["psi"].dims == ("particle",) and "x" in run["psi"].coords
    figures = list((tmp_path / "results" / "quickstart_report" / "figures").glob("*.png"))
    assert any(path.name == "quickstart_results_by_parameter.png" for path in figures)
