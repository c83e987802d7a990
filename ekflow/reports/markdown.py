"""The report's text: one Markdown section per campaign, built from its table and figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ekflow.reports import analysis
from ekflow.reports.table import CampaignTable, is_result, result_words

# A campaign with at most this many runs lists every run in its stability table; a bigger
# one (a speed sweep) lists only the runs that did not end ok.
LISTED_RUNS = 60
# The README lists every run of a small campaign, or of one with no reference (its results
# are the table), and otherwise only the runs that did not end ok.
README_LISTED_RUNS, README_LISTED_RUNS_WITHOUT_ERROR = 12, 40
DISORDER_WORDS = ("disorder", "noise", "epsilon", "perturb")


@dataclass
class Section:
    """One campaign's part of the report: its Markdown and the figures it refers to."""

    table: CampaignTable
    figures: dict[str, Path] = field(default_factory=dict)
    fronts: dict[str, analysis.Front] = field(default_factory=dict)
    fits: list[analysis.OrderFit] = field(default_factory=list)
    #: Lines under a figure, by figure kind (``maps``: one per map).
    captions: dict[str, list[str]] = field(default_factory=dict)
    #: What the report could not show, one line each (a missing or unreadable run file).
    notes: list[str] = field(default_factory=list)
    #: The results plotted against the swept physics parameters (scenes without trend diagnostics).
    physics: tuple[str, ...] = ()


def _number(value: object, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return "—"
        return f"{value:.{digits}g}"
    return str(value)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return lines


def _run_label(table: CampaignTable, row: pd.Series) -> str:
    return ", ".join(f"{name} {_number(row[name])}" for name in table.swept if name in row.index)


def _figure(section: Section, kind: str, alt: str, link) -> list[str]:
    path = section.figures.get(kind)
    return [f"![{alt}]({link(path)})", ""] if path is not None else []


def campaign_markdown(section: Section, link, full: bool = True, heading: str = "##") -> list[str]:
    """Markdown lines of one campaign.

    Parameters
    ----------
    section
        The campaign, its figures, fronts and order fits.
    link
        Turns a figure's path into the text of a Markdown link (relative to the document).
    full
        Whether to list every run of a big campaign (``report.md``) or only the summary
        tables (the README).
    heading
        The Markdown heading of the campaign's title.
    """
    table, runs = section.table, section.table.runs
    counts = runs["status"].value_counts()
    summary = ", ".join(f"{int(counts.get(state, 0))} {state}" for state in ("ok", "clogged", "diverged", "failed", "pending") if counts.get(state, 0))
    total = float(np.nansum(runs["wall_time"].to_numpy(float))) if "wall_time" in runs else math.nan
    lines = [f"{heading} {table.name} (scene `{table.scene}`)", ""]
    wall = "no run has ended yet" if math.isnan(total) else f"sum of run wall times {total:.1f} s"
    lines += [f"{len(runs)} runs ({summary}); swept {', '.join(f'`{name}`' for name in table.swept)}; {wall}.", ""]
    if section.fronts:
        lines += _speed_lines(section, link, full)
    elif table.error is not None:
        physics = [name for name in table.swept if name not in analysis.METHOD_PARAMETERS]
        why = (f"The campaign sweeps the physics ({', '.join(physics)}), so its runs are not compared on one speed–error front."
               if physics else f"Fewer than {analysis.MIN_FRONT_RUNS} runs ended ok: no speed–error front.")
        lines += [f"Error: `{table.error}`, {table.error_description}. {why}", ""]
    if "trends" in section.figures:
        lines += _figure(section, "trends", f"{table.scene}: {', '.join(table.trends)} against {table.trend_axis}", link)
    lines += _run_figure_lines(section, link)
    lines += _stability_lines(section, full)
    return lines


def _run_figure_lines(section: Section, link) -> list[str]:
    """The figures beyond the trend axis: trends per swept parameter, series, label maps; then the notes."""
    table, lines = section.table, []
    if "parameters" in section.figures:
        ended = result_words(table.runs)
        markers = "filled markers: ok" + (f", hollow: {ended.removeprefix('ok or ')}" if ended != "ok" else "")
        lines += [f"{', '.join(table.trends)} of every run that ended {ended}, against each swept "
                  f"parameter (line: mean over the other parameters; {markers}):", ""]
        lines += _figure(section, "parameters", f"{table.scene}: {', '.join(table.trends)} against each swept parameter", link)
    if "physics" in section.figures:
        names = ", ".join(f"`{name}`" for name in section.physics)
        lines += [f"{names} of every run that ended {result_words(table.runs)}, against each swept physics "
                  "parameter (a marker per run; line: mean over the other parameters):", ""]
        lines += _figure(section, "physics", f"{table.scene}: results against each swept parameter", link)
    if "series" in section.figures:
        lines += ["Time series of each run, read from its run file:", ""]
        lines += _figure(section, "series", f"{table.scene}: time series per run", link)
    if "maps" in section.figures:
        lines += [f"Final labels of the runs with the lowest and the highest {table.trend_axis}:", ""]
        lines += _figure(section, "maps", f"{table.scene}: final label maps", link)
        lines += [f"- {caption}" for caption in section.captions.get("maps", [])] + [""]
    if section.notes:
        lines += ["Notes:", ""] + [f"- {note}" for note in section.notes] + [""]
    return lines


def _speed_lines(section: Section, link, full: bool = True) -> list[str]:
    table, runs = section.table, section.table.runs
    lines = [f"Error: `{table.error}`, {table.error_description}.", ""]
    lines += _figure(section, "cost", f"{table.scene}: error against wall time", link)
    rows = []
    for level, index in analysis.cheapest_table(table):
        if index is None:
            rows.append([f"{level:.0e}", "not reached", "—", "—"])
        else:
            row = runs.loc[index]
            rows.append([f"{level:.0e}", _run_label(table, row), _number(row[table.error]), _number(row["wall_time"])])
    lines += ["Cheapest run that reaches each error level:", ""]
    lines += _table(["error ≤", "run", "error", "wall time (s)"], rows) + [""]
    front = section.fronts.get("all")
    if full and front is not None and len(front.rows):
        front_rows = [[_run_label(table, runs.loc[i]), _number(e), _number(c)] for i, c, e in zip(front.rows, front.cost, front.error)]
        lines += ["Pareto front (no other run is both cheaper and more accurate):", ""]
        lines += _table(["run", "error", "wall time (s)"], front_rows) + [""]
    ratios = analysis.family_cost_ratio(section.fronts)
    if ratios:
        values = [ratio for *_, ratio in ratios]
        mean = float(np.exp(np.mean(np.log(values))))
        lines += [f"**Corrected against standard:** at equal error ({_number(ratios[0][0])} to {_number(ratios[-1][0])}), "
                  f"the standard operators take {_number(min(values), 2)} to {_number(max(values), 2)} times the wall time of "
                  f"the corrected ones (geometric mean {_number(mean, 2)}).", ""]
        if full:
            lines += ["Wall time of `standard` over `corrected` operators at equal error, interpolated (log–log) "
                      "along each family's Pareto front:", ""]
            lines += _table(["error", "corrected (s)", "standard (s)", "standard / corrected"],
                            [[_number(e), _number(a), _number(b), _number(r, 2)] for e, a, b, r in ratios]) + [""]
    elif {"standard", "corrected"} <= set(section.fronts):
        lines += ["The `standard` and `corrected` fronts cover no common error range: no cost ratio at equal error.", ""]
    if section.fits:
        lines += _figure(section, "order", f"{table.scene}: error against resolution", link)
        fit_rows = [[fit.family, fit.label or "—", ", ".join(str(int(round(1 / h))) for h in fit.spacing), _number(fit.order, 3)]
                    for fit in section.fits]
        if full:
            lines += ["Observed order (slope of log error against log h, h = 1/nx):", ""]
            lines += _table(["operators", "runs", "nx", "order"], fit_rows) + [""]
    return lines


def _stability_lines(section: Section, full: bool) -> list[str]:
    table, runs = section.table, section.table.runs
    if full:
        whole = len(runs) <= LISTED_RUNS
    else:
        whole = len(runs) <= (README_LISTED_RUNS if table.error is not None else README_LISTED_RUNS_WITHOUT_ERROR)
    results = is_result(runs)
    ended = result_words(runs)
    listed = runs if whole else runs[~results]
    ok = runs[results]
    largest = []
    if table.stability_error is not None and not ok.empty and not whole:
        largest = [f"Largest `{table.stability_error}` over the {len(ok)} {ended} runs: {_number(float(ok[table.stability_error].max()))}.", ""]
    if listed.empty:
        return [f"Every run ended {ended}.", ""] + largest
    ratio = analysis.explicit_limit_ratio(listed)
    columns = analysis.result_columns(table)
    header = [*table.swept] + (["dt / explicit limit"] if ratio is not None else []) + columns
    header += ["wall time (s)", "status", "failed step", "reason"]
    rows = []
    for index, row in listed.iterrows():
        cells = [_number(row[name]) for name in table.swept]
        if ratio is not None:
            cells.append(_number(ratio.loc[index], 3))
        cells += [_number(row[name]) if results.loc[index] else "—" for name in columns]
        step = int(row["failed_step"]) if row["failed_step"] >= 0 else None
        # no wall_time column when no run of the campaign has ended yet
        cells += [_number(row.get("wall_time")), row["status"], _number(step), row["reason"] or ""]
        rows.append(cells)
    title = "Every run" if len(listed) == len(runs) else f"The {len(listed)} runs that did not end {ended}"
    return _stability_summary(table) + largest + [f"{title} (stability):", ""] + _table(header, rows) + [""]


def _stability_summary(table: CampaignTable) -> list[str]:
    """Per swept value, how many of its runs did not end with a result: which settings diverge."""
    runs = table.runs
    bad = ~is_result(runs)
    ended = result_words(runs)
    if not bad.any():
        return []
    parts = []
    for name in table.swept:
        counts = [f"{_number(value)} {int(bad[runs[name] == value].sum())}/{int((runs[name] == value).sum())}"
                  for value in runs[name].drop_duplicates()]
        parts.append(f"`{name}`: " + ", ".join(counts))
    reasons = runs.loc[bad, "reason"].str.split(":").str[0].value_counts()
    why = "; ".join(f"{count} × {reason or 'no reason'}" for reason, count in reasons.items())
    return [f"{int(bad.sum())} of {len(runs)} runs did not end {ended} ({why}). Runs not {ended} per swept value: "
            + "; ".join(parts) + ".", ""]


def disorder_note() -> str:
    """Whether any registered scene can start from disordered particles (looked up, not assumed)."""
    from ekflow.scenes import SCENES

    found = [f"{name}.{parameter.name}" for name in SCENES for parameter in SCENES[name].parameters
             if any(word in parameter.name.lower() for word in DISORDER_WORDS)]
    if found:
        return f"Scene parameters that start from disordered particles: {', '.join(found)} (a campaign must sweep or fix them)."
    return ("Disordered starts (ε = 0.3 dx): not yet covered — no registered scene accepts a disorder parameter "
            f"(checked {', '.join(SCENES.names())}); every flow scene starts on the Cartesian lattice.")
