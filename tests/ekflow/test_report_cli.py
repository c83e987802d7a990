"""``ekflow report`` on the command line: what it writes, the README block, and bad input."""

from __future__ import annotations

from pathlib import Path

import pytest

from ekflow.cli import main

from test_report import synthetic_campaign  # tests/ekflow is on sys.path (rootdir import mode)

README = """# project

Typed by hand.

<!-- ekflow-report:begin -->
old text
<!-- ekflow-report:end -->

After the block.
"""


def _tree(folder: Path) -> list[str]:
    return sorted(str(path.relative_to(folder)) for path in folder.rglob("*")) if folder.exists() else []


def test_report_writes_markdown_and_figures_and_only_the_readme_block(tmp_path: Path, capsys) -> None:
    campaign = synthetic_campaign(tmp_path / "synthetic")
    readme = tmp_path / "repo" / "README.md"
    readme.parent.mkdir()
    readme.write_text(README)
    assert main(["report", str(campaign), "--out", str(tmp_path / "report"), "--readme", str(readme)]) == 0
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| 1e-02 | nx 16, operators corrected, scheme implicit2 |" in report
    assert "| 1e-04 | not reached |" in report
    assert "standard / corrected" in report and "| 4 |" in report  # the hand-computed ratio, 2 digits
    assert "6 of 12 runs did not end ok (6 × runaway velocity)" in report and "`scheme`: implicit2 0/6, explicit 6/6" in report
    for name in ("synthetic_error_vs_wall_time.png", "synthetic_order.png"):
        assert (tmp_path / "report" / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (readme.parent / "docs" / "figures" / name).is_file()
    text = readme.read_text()
    before, after = README.split("old text\n")
    assert text.startswith(before.rstrip("\n")) and text.endswith(after)
    assert "old text" not in text and "](docs/figures/synthetic_error_vs_wall_time.png)" in text
    # a second run replaces the block again and changes nothing else
    assert main(["report", str(campaign), "--out", str(tmp_path / "report"), "--readme", str(readme)]) == 0
    assert readme.read_text() == text


def test_report_defaults_to_the_campaign_folder(tmp_path: Path) -> None:
    campaign = synthetic_campaign(tmp_path / "synthetic")
    assert main(["report", str(campaign)]) == 0
    assert (campaign / "report.md").is_file() and (campaign / "figures").is_dir()


@pytest.mark.parametrize(
    "arguments, words",
    [
        (["{empty}"], "has no campaign.nc"),
        (["{campaign}", "{campaign}", "--out", "{out}"], "given twice"),
        (["{campaign}", "{empty}"], "--out: required"),
        (["{campaign}", "--out", "{out}", "--readme", "{bad_readme}"], "--readme"),
        (["{campaign}", "--out", "{out}", "--readme", "{missing}"], "--readme"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path: Path, capsys, arguments, words) -> None:
    campaign = synthetic_campaign(tmp_path / "synthetic")
    empty = tmp_path / "empty"
    empty.mkdir()
    bad_readme = tmp_path / "README.md"
    bad_readme.write_text("no markers here\n")
    names = {"campaign": campaign, "empty": empty, "out": tmp_path / "out", "bad_readme": bad_readme, "missing": tmp_path / "nope.md"}
    before = {folder: _tree(folder) for folder in (campaign, empty)}
    code = main(["report"] + [argument.format(**names) for argument in arguments])
    error = capsys.readouterr().err
    assert code == 2
    assert error.startswith("ekflow: error: ") and error.count("\n") == 1 and words in error
    assert not (tmp_path / "out").exists()
    assert {folder: _tree(folder) for folder in (campaign, empty)} == before
    assert bad_readme.read_text() == "no markers here\n"
