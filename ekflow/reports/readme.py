"""Write the report's summary into a Markdown file (README.md, docs/results.md), between its two marker lines, and nowhere else."""

from __future__ import annotations

import shutil
from pathlib import Path

from ekflow.reports.table import ReportError

BEGIN = "<!-- ekflow-report:begin -->"
END = "<!-- ekflow-report:end -->"


def check_readme(path: Path) -> str:
    """The README's text, after checking that it has each marker once, begin before end.

    Raises
    ------
    ReportError
        The file is missing or its markers are not as described (nothing is written).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ReportError(f"--readme: cannot read {path}: {error.strerror or error}") from None
    lines = text.splitlines()
    begins = [i for i, line in enumerate(lines) if line.strip() == BEGIN]
    ends = [i for i, line in enumerate(lines) if line.strip() == END]
    if len(begins) != 1 or len(ends) != 1 or begins[0] > ends[0]:
        raise ReportError(f"--readme: {path} needs one line {BEGIN} followed by one line {END}")
    return text


def replace_block(text: str, block: str) -> str:
    """``text`` with the lines between the markers replaced by ``block``; the rest kept byte for byte."""
    start = text.index(BEGIN) + len(BEGIN)
    stop = text.index(END, start)
    # keep the marker lines themselves and what precedes the end marker on its line (indent)
    line_start = text.rfind("\n", 0, stop) + 1
    return text[:start] + "\n" + block.strip("\n") + "\n" + text[line_start:]


def copy_figures(figures: list[Path], readme: Path, folder: str | None = None) -> dict[Path, str]:
    """Copy figures into the project's ``docs/figures``; their links relative to ``readme``.

    ``folder`` (relative to the readme's folder) defaults to ``docs/figures`` beside a README
    at the project's root, and to ``figures`` for a file inside ``docs/`` (``docs/results.md``).
    """
    if folder is None:
        folder = "figures" if Path(readme).resolve().parent.name == "docs" else "docs/figures"
    target = Path(readme).parent / folder
    target.mkdir(parents=True, exist_ok=True)
    links = {}
    for figure in figures:
        shutil.copyfile(figure, target / figure.name)
        links[figure] = f"{folder}/{figure.name}"
    return links
