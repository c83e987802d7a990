"""campaigns/analysis.ipynb runs top to bottom against a tiny ek_corners campaign, from its own folder, so it never rots."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from ekflow.campaigns import load_campaign, run_campaign

REPOSITORY = Path(__file__).resolve().parents[2]
NOTEBOOK = REPOSITORY / "campaigns" / "analysis.ipynb"


def _tiny_campaign(tmp_path: Path, output: Path) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(
        "name: tiny\nscene: ek_corners\nparameters: {nx: 16, t_end: 0.02, E: 0.5}\n"
        "sweep:\n  grid:\n    zeta: [0, -2]\n    Re: [0.02, 1.0]\n"
        f"cluster: {{workers: 2, threads_per_worker: 1}}\noutput: {output}\n"
    )
    outcome = run_campaign(load_campaign(spec), stream=io.StringIO(), dashboard_address=":0")
    assert outcome.exit_code() == 0


def _execute(notebook_path: Path, folder: Path, monkeypatch) -> list:
    # a relative PYTHONPATH (".") would not find the project from the notebook's folder
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(REPOSITORY), os.environ.get("PYTHONPATH")])))
    notebook = nbformat.read(notebook_path, as_version=4)
    NotebookClient(notebook, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(folder)}}).execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
    assert not [output for output in outputs if output.output_type == "error"]
    return outputs


def test_analysis_notebook_runs_from_its_own_folder(tmp_path: Path, monkeypatch) -> None:
    """Run where it lives, as a user opens it, with the campaign named by EKFLOW_CAMPAIGN."""
    _tiny_campaign(tmp_path, tmp_path / "tiny")
    monkeypatch.setenv("EKFLOW_CAMPAIGN", str(tmp_path / "tiny"))
    outputs = _execute(NOTEBOOK, NOTEBOOK.parent, monkeypatch)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "campaign tiny: scene ek_corners, 4 runs" in text and "swept: zeta, Re" in text
    images = [output for output in outputs if "image/png" in output.get("data", {})]
    assert len(images) == 2  # the sweep plot and the two-panel field plot


def test_the_notebook_finds_the_projects_results_without_the_variable(tmp_path: Path, monkeypatch) -> None:
    """From PROJECT/campaigns, the default results/quickstart is the project's, not the folder's."""
    project = tmp_path / "project"
    (project / "campaigns").mkdir(parents=True)
    (project / "pyproject.toml").write_text("[project]\nname = 'copy'\n")
    shutil.copy(NOTEBOOK, project / "campaigns" / NOTEBOOK.name)
    _tiny_campaign(tmp_path, project / "results" / "quickstart")
    monkeypatch.delenv("EKFLOW_CAMPAIGN", raising=False)
    outputs = _execute(project / "campaigns" / NOTEBOOK.name, project / "campaigns", monkeypatch)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "campaign tiny: scene ek_corners, 4 runs" in text
