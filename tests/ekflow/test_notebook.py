"""campaigns/analysis.ipynb runs top to bottom against a tiny ek_corners campaign, so it never rots."""

from __future__ import annotations

import io
import os
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from ekflow.campaigns import load_campaign, run_campaign

REPOSITORY = Path(__file__).resolve().parents[2]
NOTEBOOK = REPOSITORY / "campaigns" / "analysis.ipynb"


def test_analysis_notebook_runs_on_a_tiny_campaign(tmp_path: Path, monkeypatch) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(
        "name: tiny\nscene: ek_corners\nparameters: {nx: 16, t_end: 0.02, E: 0.5}\n"
        "sweep:\n  grid:\n    zeta: [0, -2]\n    Re: [0.02, 1.0]\n"
        f"cluster: {{workers: 2, threads_per_worker: 1}}\noutput: {tmp_path / 'tiny'}\n"
    )
    outcome = run_campaign(load_campaign(spec), stream=io.StringIO(), dashboard_address=":0")
    assert outcome.exit_code() == 0
    monkeypatch.setenv("EKFLOW_CAMPAIGN", str(tmp_path / "tiny"))
    # the kernel starts in tmp_path: a relative PYTHONPATH (".") would not find the project there
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(REPOSITORY), os.environ.get("PYTHONPATH")])))
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(notebook, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
    assert not [output for output in outputs if output.output_type == "error"]
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "campaign tiny: scene ek_corners, 4 runs" in text and "swept: zeta, Re" in text
    images = [output for output in outputs if "image/png" in output.get("data", {})]
    assert len(images) == 2  # the sweep plot and the two-panel field plot
