"""The report's figures: error against wall time, error against resolution, a scene's trends
against its trend axis and against each swept parameter, time series per run, label maps.

matplotlib with the Agg backend (no display); every axis is labelled with its units, errors
and wall times are on log scales because they span decades.
"""

from __future__ import annotations

import textwrap

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

from ekflow.reports.analysis import FAMILY_COLUMN, SCHEME_COLUMN, Front, OrderFit  # noqa: E402
from ekflow.reports.runfiles import LabelMap, RunSeries  # noqa: E402
from ekflow.reports.table import CampaignTable, is_result, result_runs  # noqa: E402

SCHEME_COLOURS = {"explicit": "tab:red", "implicit1": "tab:blue", "implicit2": "tab:green"}
FAMILY_MARKERS = {"standard": "o", "corrected": "s"}
FAMILY_LINES = {"standard": "--", "corrected": "-"}
DEFAULT_COLOUR, DEFAULT_MARKER = "tab:purple", "D"
#: Image labels (ekflow.scenes.images, ekflow.scenes.discharge): pore, carbon, Li2O2 deposit.
LABEL_NAMES = ("pore", "carbon", "Li2O2 deposit")
LABEL_COLOURS = ("#d6e6f4", "#404040", "tab:orange")
#: A positive axis spanning at least this ratio is drawn on a log scale.
LOG_SPAN = 30.0


def _error_label(table: CampaignTable) -> str:
    return f"{table.error} (dimensionless)"


def plot_error_against_cost(table: CampaignTable, fronts: dict[str, Front], path: Path) -> Path:
    """Error against wall time, one marker per ok run, with each operator family's Pareto front.

    Parameters
    ----------
    table
        The campaign; its ``error`` must not be ``None``.
    fronts
        Pareto front per operator family (``"all"`` for the campaign's overall front).
    path
        Where to write the PNG.
    """
    runs = table.runs
    ok = runs[is_result(runs) & np.isfinite(runs[table.error]) & (runs[table.error] > 0)]
    figure, axes = plt.subplots(figsize=(7.0, 5.0), constrained_layout=True)
    schemes = sorted(set(ok[SCHEME_COLUMN])) if SCHEME_COLUMN in ok else []
    families = sorted(set(ok[FAMILY_COLUMN])) if FAMILY_COLUMN in ok else []
    for _, row in ok.iterrows():
        colour = SCHEME_COLOURS.get(row.get(SCHEME_COLUMN), DEFAULT_COLOUR)
        marker = FAMILY_MARKERS.get(row.get(FAMILY_COLUMN), DEFAULT_MARKER)
        axes.scatter(row["wall_time"], row[table.error], c=colour, marker=marker, s=36, alpha=0.75, edgecolors="none")
    handles = [Line2D([], [], color=SCHEME_COLOURS.get(s, DEFAULT_COLOUR), marker="o", ls="", label=f"scheme {s}") for s in schemes]
    handles += [Line2D([], [], color="grey", marker=FAMILY_MARKERS.get(f, DEFAULT_MARKER), ls="", label=f"operators {f}") for f in families]
    for family, front in fronts.items():
        if family == "all" or len(front.cost) == 0:
            continue
        axes.plot(front.cost, front.error, color="black", ls=FAMILY_LINES.get(family, ":"), lw=1.2)
        handles.append(Line2D([], [], color="black", ls=FAMILY_LINES.get(family, ":"), label=f"Pareto front, {family}"))
    overall = fronts.get("all")
    if overall is not None and len(overall.cost):
        axes.scatter(overall.cost, overall.error, s=110, facecolors="none", edgecolors="black", linewidths=1.2)
        handles.append(Line2D([], [], color="black", marker="o", mfc="none", ms=10, ls="", label="on the overall front"))
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("wall time of the run (s)")
    axes.set_ylabel(_error_label(table))
    axes.set_title(f"{table.scene}: error against cost ({len(ok)} ok runs of {len(runs)})")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(handles=handles, fontsize=8, loc="best")
    return _save(figure, path)


def plot_error_against_resolution(table: CampaignTable, fits: list[OrderFit], path: Path) -> Path:
    """Error against particle spacing h = 1/nx, one line per group of runs, with its fitted order."""
    families = sorted({fit.family for fit in fits})
    figure, panels = plt.subplots(1, len(families), figsize=(6.0 * len(families), 8.0), squeeze=False, sharey=True, constrained_layout=True)
    for panel, family in zip(panels[0], families):
        chosen = [fit for fit in fits if fit.family == family]
        colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(chosen), 1)))
        for colour, fit in zip(colours, chosen):
            style = FAMILY_LINES.get(family, "-")
            panel.plot(fit.spacing, fit.error, marker=FAMILY_MARKERS.get(family, DEFAULT_MARKER), ls=style, color=colour,
                       label=f"{fit.label or 'all runs'}: order {fit.order:.2f}")
        spacing = np.array(sorted({h for fit in chosen for h in fit.spacing}))
        if spacing.size >= 2 and chosen:
            # a slope-2 guide through the geometric middle of the data, for the eye
            middle = np.exp(np.mean(np.log(np.concatenate([fit.error for fit in chosen]))))
            guide = middle * (spacing / np.exp(np.mean(np.log(spacing)))) ** 2
            panel.plot(spacing, guide, color="grey", ls=":", label="slope 2")
        panel.set_xscale("log")
        panel.set_yscale("log")
        panel.xaxis.set_minor_formatter(NullFormatter())  # minor labels of a short decade overlap
        if spacing.size:
            panel.set_xticks(spacing, [f"1/{round(1 / h)}" for h in spacing])
        panel.set_xlabel("particle spacing h = 1/nx (units of L)")
        panel.set_title(f"operators {family}" if family != "-" else table.scene)
        panel.grid(True, which="both", alpha=0.3)
        # below the panel: a dozen curves' labels would hide the data
        panel.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)
    panels[0][0].set_ylabel(_error_label(table))
    figure.suptitle(f"{table.scene}: observed order of convergence")
    return _save(figure, path)


def plot_trends(table: CampaignTable, path: Path) -> Path:
    """Each of the scene's trend diagnostics against its trend axis, result runs only, one line per value of the other swept parameters."""
    runs = result_runs(table.runs)
    others = [name for name in table.swept if name != table.trend_axis and runs[name].nunique() > 1]
    figure, panels = plt.subplots(1, len(table.trends), figsize=(4.2 * len(table.trends), 3.6), squeeze=False)
    for panel, name in zip(panels[0], table.trends):
        groups = runs.groupby(others) if others else [((), runs)]
        for key, group in groups:
            key = key if isinstance(key, tuple) else (key,)
            group = group.sort_values(table.trend_axis)
            label = ", ".join(f"{n} {v:g}" if isinstance(v, (int, float)) else f"{n} {v}" for n, v in zip(others, key)) or None
            panel.plot(group[table.trend_axis], group[name], marker="o", markersize=3, label=label)
        panel.set_xlabel(f"{table.trend_axis} (dimensionless)")
        panel.set_ylabel(name)
        panel.grid(alpha=0.3)
    if others:
        panels[0][0].legend(fontsize=6)
    figure.suptitle(f"{table.scene}: {', '.join(table.trends)} against {table.trend_axis}")
    figure.tight_layout()
    return _save(figure, path)


def plot_trends_by_parameter(table: CampaignTable, axes: list[str], path: Path) -> Path:
    """Each trend diagnostic (rows) against each swept parameter (columns), result runs only.

    Every run is a marker (filled: ``ok``, hollow: any other result status such as ``clogged``);
    the line joins the mean over the other swept parameters at each value.
    """
    runs = result_runs(table.runs)
    figure, panels = plt.subplots(len(table.trends), len(axes), figsize=(3.3 * len(axes), 2.9 * len(table.trends)), squeeze=False)
    for row, name in enumerate(table.trends):
        for column, axis in enumerate(axes):
            panel = panels[row][column]
            values = runs[[axis, name]].astype(float).dropna()
            for status, group in runs.loc[values.index].groupby("status"):
                filled = status == "ok"
                panel.scatter(group[axis], group[name], s=14, marker="o", alpha=0.6,
                              facecolors="tab:blue" if filled else "none", edgecolors="tab:blue", label=status)
            mean = values.groupby(axis)[name].mean()
            panel.plot(mean.index, mean.to_numpy(), color="tab:red", lw=1.2, label="mean")
            _log_if_wide(panel, values[axis].to_numpy(), "x")
            _log_if_wide(panel, values[name].to_numpy(), "y")
            panel.set_xlabel(f"{axis} (dimensionless)")
            if column == 0:
                panel.set_ylabel(name)
            panel.grid(alpha=0.3)
    panels[0][0].legend(fontsize=6)
    title = f"{table.scene}: {', '.join(table.trends)} against each swept parameter ({len(runs)} result runs)"
    figure.suptitle(textwrap.fill(title, width=max(36, 48 * len(axes))), fontsize=9)
    figure.tight_layout()
    return _save(figure, path)


def plot_series(table: CampaignTable, series: RunSeries, path: Path) -> Path:
    """Each plotted series against time, one line per run, coloured by the trend axis value (if any)."""
    names = series.names()
    runs = table.runs
    axis = table.trend_axis
    levels = sorted(runs.loc[list(series.series), axis].unique()) if axis else []
    colours = {level: plt.cm.viridis(i / max(len(levels) - 1, 1)) for i, level in enumerate(levels)}
    figure, panels = plt.subplots(1, len(names), figsize=(4.6 * len(names), 3.6), squeeze=False)
    for panel, name in zip(panels[0], names):
        every = []
        for index, values in series.series.items():
            if name not in values:
                continue
            colour = colours.get(runs.loc[index, axis], DEFAULT_COLOUR) if axis else DEFAULT_COLOUR
            panel.plot(values["time"], values[name], color=colour, lw=0.9, alpha=0.8)
            every.append(values[name])
        if every:
            _log_if_wide(panel, np.concatenate(every), "y")
        # discharges at different rates end at times decades apart: log time where they do
        times = np.concatenate([values["time"] for values in series.series.values()])
        _log_if_wide(panel, times[times > 0], "x")
        panel.set_xlabel("time (units of L/U)")
        panel.set_ylabel(name)
        panel.grid(alpha=0.3)
    if levels:
        handles = [Line2D([], [], color=colours[level], label=f"{axis} {level:g}" if isinstance(level, (int, float, np.number)) else f"{axis} {level}")
                   for level in levels]
        panels[0][0].legend(handles=handles, fontsize=6)
    figure.suptitle(f"{table.scene}: {', '.join(names)} against time ({len(series.series)} runs)")
    figure.tight_layout()
    return _save(figure, path)


def plot_label_maps(table: CampaignTable, maps: list[tuple[str, LabelMap]], path: Path) -> Path:
    """The final label map (x, y coloured by label) of each given 2D run, titled by its caption.

    The particles sit on a lattice (voxel centres, or ``refine`` per voxel), so the map is
    that lattice as an image; places without a particle stay blank.
    """
    figure, panels = plt.subplots(1, len(maps), figsize=(4.4 * len(maps), 4.8), squeeze=False)
    colours = ListedColormap(LABEL_COLOURS)
    norm = BoundaryNorm(np.arange(len(LABEL_COLOURS) + 1) - 0.5, len(LABEL_COLOURS))
    for panel, (caption, labels) in zip(panels[0], maps):
        image, extent = _lattice_image(labels)
        panel.imshow(image, origin="lower", extent=extent, cmap=colours, norm=norm, interpolation="nearest")
        panel.set_xlabel("x (units of L; air side at x < 0)")
        panel.set_ylabel("y (units of L)")
        panel.set_title(caption.replace(": ", "\n", 1), fontsize=8)
    handles = [Patch(color=colour, label=name) for colour, name in zip(LABEL_COLOURS, LABEL_NAMES)]
    figure.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    figure.suptitle(f"{table.scene}: final labels")
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    return _save(figure, path)


def _lattice_image(labels: LabelMap) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The labels on the particles' lattice as a masked (ny, nx) image, and its extent."""
    x, y = labels.points[:, 0], labels.points[:, 1]
    steps = np.diff(np.unique(np.round(x, 9)))
    spacing = float(steps[steps > 0].min()) if np.any(steps > 0) else 1.0
    column = np.rint((x - x.min()) / spacing).astype(int)
    row = np.rint((y - y.min()) / spacing).astype(int)
    image = np.ma.masked_all((row.max() + 1, column.max() + 1))
    image[row, column] = labels.label
    half = spacing / 2.0
    return image, (x.min() - half, x.max() + half, y.min() - half, y.max() + half)


def _log_if_wide(panel, values: np.ndarray, which: str) -> None:
    """A log scale on ``which`` axis where the values are positive and span :data:`LOG_SPAN` or more."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size and values.min() > 0 and values.max() / values.min() >= LOG_SPAN:
        (panel.set_xscale if which == "x" else panel.set_yscale)("log")


def _save(figure: plt.Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
