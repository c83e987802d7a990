"""Build the report: read every campaign, then write figures, ``report.md`` and the README block.

Every input is checked before anything is written, so bad input leaves no file behind. Run
files are read only for the series and label maps: a missing or unreadable one is a note in
the report, not an error.
"""

from __future__ import annotations

import dataclasses

import datetime as _dt
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import pandas as pd

from ekflow.reports import analysis, figures, runfiles
from ekflow.reports.markdown import Section, campaign_markdown, disorder_note
from ekflow.reports.readme import check_readme, copy_figures, replace_block
from ekflow.reports.table import CampaignTable, ReportError, is_result, read_campaign
from ekflow.campaigns.store import write_text_atomically


@dataclass
class ReportOutcome:
    """What :func:`build_report` wrote."""

    report: Path
    figures: list[Path]
    readme: Path | None
    sections: list[Section]


def build_report(
    outputs: Sequence[Path | str], out: Path | str, readme: Path | str | None = None, command: str = "ekflow report"
) -> ReportOutcome:
    """Write ``out/report.md`` and ``out/figures/*.png`` for the campaigns in ``outputs``.

    Parameters
    ----------
    outputs
        Campaign output folders, each with its ``campaign.nc``.
    out
        The report's folder.
    readme
        A README.md whose block between the ``ekflow-report`` markers is replaced by the
        summary; the figures are copied to ``docs/figures`` beside it.
    command
        The command line, recorded in the report.

    Raises
    ------
    ReportError
        A folder without a readable ``campaign.nc``, two outputs of one campaign name, or a
        README without its markers; nothing is written then.
    """
    if not outputs:
        raise ReportError("OUTPUT: give at least one campaign folder")
    tables = [read_campaign(output) for output in outputs]
    names = [table.name for table in tables]
    for name in names:
        if names.count(name) > 1:
            raise ReportError(f"OUTPUT: campaign {name!r} is given twice; give each campaign folder once")
    readme_text = check_readme(Path(readme)) if readme is not None else None
    out = Path(out)
    sections, written = [], []
    for table in tables:
        section = Section(table)
        if analysis.is_method_sweep(table):
            section.fronts = analysis.fronts(table)
            section.fits = analysis.order_fits(table)
            if section.fronts["all"].rows.size:
                section.figures["cost"] = figures.plot_error_against_cost(
                    table, section.fronts, out / "figures" / f"{table.name}_error_vs_wall_time.png")
            if section.fits:
                section.figures["order"] = figures.plot_error_against_resolution(
                    table, section.fits, out / "figures" / f"{table.name}_order.png")
        if table.trend_axis and table.trends and is_result(table.runs).any():
            section.figures["trends"] = figures.plot_trends(table, out / "figures" / f"{table.name}_trends.png")
        _parameter_figure(table, section, out)
        _physics_figure(table, section, out)
        _run_file_figures(table, section, out)
        written += list(section.figures.values())
        sections.append(section)
    report_text = _document(sections, lambda path: f"figures/{path.name}", command, full=True)
    report = write_text_atomically(out / "report.md", report_text)
    readme_path = None
    if readme_text is not None:
        readme_path = Path(readme)
        links = copy_figures(written, readme_path)
        block = _document(sections, lambda path: links[path], command, full=False)
        write_text_atomically(readme_path, replace_block(readme_text, block))
    return ReportOutcome(report, written, readme_path, sections)


def _parameter_figure(table: CampaignTable, section: Section, out: Path) -> None:
    """The trend diagnostics against each swept parameter, where more than the trend axis is swept."""
    axes = analysis.parameter_axes(table)
    if table.trends and is_result(table.runs).any() and any(axis != table.trend_axis for axis in axes):
        section.figures["parameters"] = figures.plot_trends_by_parameter(table, axes, out / "figures" / f"{table.name}_trends_by_parameter.png")


def _physics_figure(table: CampaignTable, section: Section, out: Path) -> None:
    """A scene without trend diagnostics: its varying results against each swept physics parameter.

    The results are :func:`analysis.result_columns` (the error, or the diagnostics that vary,
    flow rates first); the physics parameters are the numeric swept ones that are not how the
    problem is discretised (:data:`analysis.METHOD_PARAMETERS`).
    """
    if table.trends or not is_result(table.runs).any():
        return
    axes = [name for name in analysis.parameter_axes(table) if name not in analysis.METHOD_PARAMETERS]
    results = tuple(analysis.result_columns(table, limit=4))
    if axes and results:
        section.physics = results
        section.figures["physics"] = figures.plot_trends_by_parameter(
            dataclasses.replace(table, trends=results), axes, out / "figures" / f"{table.name}_results_by_parameter.png")


def _run_file_figures(table: CampaignTable, section: Section, out: Path) -> None:
    """Series against time and the final label maps, from the run files that have them."""
    series = runfiles.read_series(table)
    section.notes += series.notes
    if series.series and series.names():
        section.figures["series"] = figures.plot_series(table, series, out / "figures" / f"{table.name}_series.png")
    rows = [table.runs.loc[index] for index in analysis.extreme_runs(table)]
    # the maps are of labels that change during a run (a deposit grows), keyed off the files
    if not rows or not any(runfiles.has_evolving_labels(table, row) for row in rows):
        return
    maps, captions = [], []
    for row in rows:
        labels, problem = runfiles.read_labels(table, row)
        if problem is not None:
            section.notes.append(f"{problem}; no label map")
        elif labels.dim != 2:
            section.notes.append(f"label maps are drawn for 2D runs only; the run at {table.trend_axis} {_value(row[table.trend_axis])} is {labels.dim}D")
        else:
            caption = _run_caption(table, row)
            maps.append((caption, labels))
            captions.append(caption)
    if maps:
        section.figures["maps"] = figures.plot_label_maps(table, maps, out / "figures" / f"{table.name}_label_maps.png")
        section.captions["maps"] = captions


def _run_caption(table: CampaignTable, row: pd.Series) -> str:
    """``Da 0.1 (zeta -2, E 0): clogged, capacity 14.4, clogging_time 105``."""
    others = ", ".join(f"{name} {_value(row[name])}" for name in analysis.parameter_axes(table) if name != table.trend_axis)
    results = ", ".join(f"{name} {_value(row[name])}" for name in table.trends)
    head = f"{table.trend_axis} {_value(row[table.trend_axis])}" + (f" ({others})" if others else "")
    return f"{head}: {row['status']}" + (f", {results}" if results else "")


def _value(value: object) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _document(sections: list[Section], link, command: str, full: bool) -> str:
    """report.md (``full``: title, every section) or the README block (headings one level down)."""
    heading = "##" if full else "###"
    lines = ["# ekflow report", ""] if full else []
    lines += [f"Generated by `{command}` on {_dt.date.today().isoformat()} from {len(sections)} campaigns "
              f"({_hosts(sections)}). Wall times are those of each run on its dask worker "
              "(one numba thread each); the machine may have been shared.", ""]
    for section in sections:
        lines += campaign_markdown(section, link, full=full, heading=heading)
    lines += [f"{heading} Disordered starts", "", disorder_note(), ""]
    return "\n".join(lines)


def _hosts(sections: list[Section]) -> str:
    """Where the campaigns ran, from their ``provenance.json``."""
    seen = []
    for section in sections:
        try:
            record = json.loads((section.table.folder / "provenance.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        text = f"{record.get('cpu_count', '?')} cores, started {record.get('started', '?')[:10]}"
        if text not in seen:
            seen.append(text)
    return "; ".join(seen) if seen else "no provenance.json found"
