"""What the report computes from a :class:`~ekflow.reports.table.CampaignTable`.

Pareto fronts per operator family, the cheapest run per error level, the corrected-vs-standard
cost ratio at equal error, observed orders where ``nx`` was swept, and the time step against
the explicit viscous limit for the stability tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ekflow.reports.orders import fit_order
from ekflow.reports.pareto import ERROR_LEVELS, cheapest_per_level, cost_ratio, pareto_front
from ekflow.reports.table import CampaignTable, is_result

SCHEME_COLUMN, FAMILY_COLUMN = "scheme", "operators"
# dt follows the spacing in most sweeps: it never splits a convergence curve.
NOT_GROUPING = ("nx", "dt")
# Bookkeeping, not results: left out of the runs tables of scenes without a reference.
BOOKKEEPING_PREFIXES = ("n_", "newton_", "reached_")
BOOKKEEPING_SUFFIXES = ("_iterations", "_step", "_residual")
BOOKKEEPING = ("dt", "t_final", "wall_time", "failed_step")
# How a problem is discretised, not which problem it is: a Pareto front across runs makes
# sense only when every swept parameter is one of these (same physics, different cost).
METHOD_PARAMETERS = ("nx", "h_per_dx", "operators", "scheme", "frame", "kernel", "dt")


@dataclass
class Front:
    """A Pareto front: the runs' row indices, wall times and errors, by increasing cost."""

    rows: np.ndarray
    cost: np.ndarray
    error: np.ndarray


@dataclass
class OrderFit:
    """One convergence curve: the runs that differ only in ``nx``, and the fitted slope."""

    family: str
    label: str
    spacing: np.ndarray
    error: np.ndarray
    order: float
    rows: list[int] = field(default_factory=list)


#: A speed–error front of fewer ok runs says nothing about cost against accuracy.
MIN_FRONT_RUNS = 3


def is_method_sweep(table: CampaignTable) -> bool:
    """Whether the campaign is a speed study: an error, only discretisation parameters swept,
    and at least :data:`MIN_FRONT_RUNS` ok runs (a sweep in which most runs diverge is a
    stability study)."""
    if table.error is None or not all(name in METHOD_PARAMETERS for name in table.swept):
        return False
    return len(ok_runs(table)) >= MIN_FRONT_RUNS


def ok_runs(table: CampaignTable) -> pd.DataFrame:
    """The runs that ended with a result (:func:`~ekflow.reports.table.is_result`) and report a finite positive error."""
    runs = table.runs
    if table.error is None:
        return runs.iloc[0:0]
    error = runs[table.error].astype(float)
    return runs[is_result(runs) & np.isfinite(error) & (error > 0) & np.isfinite(runs["wall_time"])]


def fronts(table: CampaignTable) -> dict[str, Front]:
    """Pareto front (wall time, error) of each operator family, and of all runs as ``"all"``."""
    runs = ok_runs(table)
    groups = {"all": runs}
    if FAMILY_COLUMN in runs.columns:
        groups.update({str(family): group for family, group in runs.groupby(FAMILY_COLUMN)})
    result = {}
    for name, group in groups.items():
        cost, error = group["wall_time"].to_numpy(float), group[table.error].to_numpy(float)
        chosen = pareto_front(cost, error)
        result[name] = Front(group.index.to_numpy()[chosen], cost[chosen], error[chosen])
    return result


def cheapest_table(table: CampaignTable, levels: tuple[float, ...] = ERROR_LEVELS) -> list[tuple[float, int | None]]:
    """``(level, row index of the cheapest ok run reaching it, or None)`` for each level."""
    runs = ok_runs(table)
    chosen = cheapest_per_level(runs["wall_time"].to_numpy(float), runs[table.error].to_numpy(float), levels)
    return [(level, None if index is None else int(runs.index[index])) for level, index in zip(levels, chosen)]


def family_cost_ratio(all_fronts: dict[str, Front], reference: str = "corrected", other: str = "standard") -> list[tuple]:
    """Wall time of ``other`` over ``reference`` at equal error along their fronts (see :func:`cost_ratio`)."""
    if reference not in all_fronts or other not in all_fronts:
        return []
    first, second = all_fronts[reference], all_fronts[other]
    return cost_ratio((first.cost, first.error), (second.cost, second.error))


def order_fits(table: CampaignTable) -> list[OrderFit]:
    """One fit per group of ok runs that share every swept value except ``nx`` (and ``dt``)."""
    if table.error is None or "nx" not in table.swept:
        return []
    runs = ok_runs(table)
    grouping = [name for name in table.swept if name not in NOT_GROUPING]
    groups = runs.groupby(grouping, sort=True) if grouping else [((), runs)]
    fits = []
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        if group["nx"].nunique() < 2:
            continue
        group = group.sort_values("nx")
        spacing = 1.0 / group["nx"].to_numpy(float)
        error = group[table.error].to_numpy(float)
        labels = dict(zip(grouping, key))
        family = str(labels.pop(FAMILY_COLUMN, group[FAMILY_COLUMN].iloc[0] if FAMILY_COLUMN in group else "-"))
        label = " ".join(f"{name}={_text(value)}" for name, value in labels.items())
        fits.append(OrderFit(family, label, spacing, error, fit_order(spacing, error), list(group.index)))
    return fits


def parameter_axes(table: CampaignTable) -> list[str]:
    """The swept parameters to plot each trend diagnostic against, the trend axis first.

    Numeric ones with more than one value among the result runs; bookkeeping (``dt``) and
    parameters zipped with the trend axis are left out: they change with it and only restate it.
    """
    runs = table.runs[is_result(table.runs)]
    tied = set(table.zipped) - {table.trend_axis} if table.trend_axis in table.zipped else set()
    axes = []
    for name in table.swept:
        if name in BOOKKEEPING or name in tied or name not in runs.columns:
            continue
        if pd.api.types.is_numeric_dtype(runs[name]) and not pd.api.types.is_bool_dtype(runs[name]) and runs[name].nunique() > 1:
            axes.append(name)
    axes.sort(key=lambda name: name != table.trend_axis)
    return axes


def extreme_runs(table: CampaignTable) -> list[int]:
    """Row indices of the result runs with the lowest and the highest trend-axis value (the
    first of each in campaign order); one index if they coincide, none without a trend axis."""
    runs = table.runs[is_result(table.runs)]
    if not table.trend_axis or runs.empty:
        return []
    values = pd.to_numeric(runs[table.trend_axis], errors="coerce")
    if values.isna().all():
        return []
    lowest, highest = int(values.idxmin()), int(values.idxmax())
    return [lowest] if lowest == highest else [lowest, highest]


def explicit_limit_ratio(runs: pd.DataFrame) -> pd.Series | None:
    """dt over the explicit viscous limit 0.1 h² Re (h = h_per_dx / nx), where the runs say both.

    ``dt`` is the step the run used (its ``dt`` diagnostic, else the ``dt`` parameter).
    """
    needed = ("Re", "nx", "h_per_dx")
    if any(name not in runs.columns for name in needed):
        return None
    dt = runs["dt_diagnostic"] if "dt_diagnostic" in runs.columns else runs.get("dt")
    if dt is None:
        return None
    h = runs["h_per_dx"].astype(float) / runs["nx"].astype(float)
    return pd.to_numeric(dt, errors="coerce") / (0.1 * h * h * runs["Re"].astype(float))


def result_columns(table: CampaignTable, limit: int = 5) -> list[str]:
    """Diagnostics worth a column: the error if any, else those that vary, bookkeeping left out."""
    if table.error is not None:
        return [table.error] + ([table.stability_error] if table.stability_error is not None else [])
    runs, chosen = table.runs, []
    for name in runs.columns:
        if name in table.swept or name in BOOKKEEPING or not pd.api.types.is_float_dtype(runs[name]):
            continue
        if name.startswith(BOOKKEEPING_PREFIXES) or name.endswith(BOOKKEEPING_SUFFIXES):
            continue
        if runs[name].nunique(dropna=True) > 1:
            chosen.append(name)
    # what a flow study is about first: flow rates and permeability
    chosen.sort(key=lambda name: 0 if ("flow_rate" in name or "permeability" in name) else 1)
    return chosen[:limit]


def _text(value: object) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)
