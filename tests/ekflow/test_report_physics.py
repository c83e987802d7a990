"""``ekflow report`` on a physics sweep of a scene without trend diagnostics (the quickstart's ek_corners)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib.image

from ekflow.campaigns import load_campaign, run_campaign
from ekflow.cli import main


def test_a_physics_sweep_plots_its_results_against_each_swept_parameter(client, tmp_path: Path, capsys) -> None:
    spec = tmp_path / "q.yaml"
    spec.write_text(
        "name: q\nscene: ek_corners\nparameters: {method: march, t_end: 0.02, E: 0.5}\n"
        "sweep:\n  grid: {zeta: [0, -2, -4], scheme: [implicit1, implicit2]}\n  zip: {nx: [16, 20], dt: [0.005, 0.004]}\n"
        f"output: {tmp_path / 'q'}\n"
    )
    assert run_campaign(load_campaign(spec), client=client, stream=io.StringIO()).exit_code() == 0
    assert main(["report", str(tmp_path / "q"), "--out", str(tmp_path / "report")]) == 0
    assert "and 1 figures" in capsys.readouterr().out
    figure = tmp_path / "report" / "figures" / "q_results_by_parameter.png"
    assert matplotlib.image.imread(figure).shape[0] > 200
    text = (tmp_path / "report" / "report.md").read_text()
    assert "against each swept physics parameter" in text and "flow_rate" in text
    assert "figures/q_results_by_parameter.png" in text
