"""Cost against error: the Pareto front, the cheapest run per error level, cost ratios.

Every function takes plain arrays (one entry per run) so that a test can check it against a
hand-computed answer; runs whose cost or error is not a finite positive number (a diverged
run, a pending one) never count.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

ERROR_LEVELS = (1e-1, 1e-2, 1e-3, 1e-4)


def _usable(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    return np.isfinite(cost) & np.isfinite(error) & (cost > 0) & (error > 0)


def pareto_front(cost: Sequence[float], error: Sequence[float]) -> np.ndarray:
    """Indices of the runs that no other run beats in both cost and error.

    Parameters
    ----------
    cost, error
        One value per run (wall time in s, the scene's error).

    Returns
    -------
    numpy.ndarray
        Indices into ``cost``, by increasing cost (and so decreasing error). Of runs with equal
        cost and error only the first is kept.
    """
    cost, error = np.asarray(cost, dtype=float), np.asarray(error, dtype=float)
    candidates = np.flatnonzero(_usable(cost, error))
    # by cost, ties by error: a run is on the front when its error beats every cheaper run's
    order = candidates[np.lexsort((error[candidates], cost[candidates]))]
    front, best = [], np.inf
    for index in order:
        if error[index] < best:
            front.append(index)
            best = error[index]
    return np.asarray(front, dtype=int)


def cheapest_per_level(
    cost: Sequence[float], error: Sequence[float], levels: Sequence[float] = ERROR_LEVELS
) -> list[int | None]:
    """For each error level, the index of the cheapest run whose error is at most that level.

    Returns
    -------
    list
        One entry per level: a run index, or ``None`` when no run reaches the level.
    """
    cost, error = np.asarray(cost, dtype=float), np.asarray(error, dtype=float)
    usable = _usable(cost, error)
    chosen: list[int | None] = []
    for level in levels:
        reaching = np.flatnonzero(usable & (error <= level))
        chosen.append(int(reaching[np.argmin(cost[reaching])]) if reaching.size else None)
    return chosen


def cost_on_front(front_cost: Sequence[float], front_error: Sequence[float], level: float) -> float:
    """Wall time needed to reach ``level`` along a Pareto front, interpolated in log–log.

    Between two front runs the cost is taken as a power law of the error (straight in the
    log–log plot); outside the front's error range the answer is NaN (no extrapolation).

    Parameters
    ----------
    front_cost, front_error
        The front, by increasing cost (see :func:`pareto_front`).
    level
        The error to reach.
    """
    cost, error = np.asarray(front_cost, dtype=float), np.asarray(front_error, dtype=float)
    if cost.size == 0 or not (error.min() <= level <= error.max()):
        return float("nan")
    if cost.size == 1:
        return float(cost[0])
    # np.interp needs increasing abscissae: the front's error decreases with cost
    log_cost = np.interp(np.log(level), np.log(error[::-1]), np.log(cost[::-1]))
    return float(np.exp(log_cost))


def cost_ratio(
    reference: tuple[Sequence[float], Sequence[float]],
    other: tuple[Sequence[float], Sequence[float]],
    levels: Sequence[float] | None = None,
    points: int = 5,
) -> list[tuple[float, float, float, float]]:
    """Wall time of ``other`` over that of ``reference`` at equal error, along both fronts.

    Parameters
    ----------
    reference, other
        ``(cost, error)`` of each family's Pareto front, by increasing cost.
    levels
        Errors at which to compare; default ``points`` levels spaced evenly in log over the
        error range both fronts cover.

    Returns
    -------
    list of (level, reference cost, other cost, other / reference)
        Only the levels both fronts reach; empty when their error ranges do not overlap.
    """
    low = max(np.min(reference[1]), np.min(other[1])) if len(reference[1]) and len(other[1]) else np.nan
    high = min(np.max(reference[1]), np.max(other[1])) if len(reference[1]) and len(other[1]) else np.nan
    if levels is None:
        if not (np.isfinite(low) and np.isfinite(high) and low <= high):
            return []
        levels = np.geomspace(low, high, points) if high > low else np.array([low])
    rows = []
    for level in levels:
        first = cost_on_front(reference[0], reference[1], float(level))
        second = cost_on_front(other[0], other[1], float(level))
        if np.isfinite(first) and np.isfinite(second):
            rows.append((float(level), first, second, second / first))
    return rows
