"""The order a campaign's runs are sent in: the costliest first.

A campaign ends when its last run does: started last, a long run would keep one worker busy
while the others have nothing left. Each run's cost is its wall time when an earlier
invocation of the campaign measured it (``--force``, or a run done again after a failure),
else the scene's estimate (:meth:`ekflow.scenes.scene.Scene.estimated_cost`) in seconds by
the ratio of measured times to estimates over the runs that have both.
"""

from __future__ import annotations

import math
import statistics
from typing import Any, Mapping, Sequence

from ekflow.campaigns.expand import Run


def run_costs(runs: Sequence[Run], known: Mapping[str, Mapping[str, Any]] | None = None) -> list[float | None]:
    """Each run's expected cost, in seconds where measured, ``None`` where nothing is known.

    Parameters
    ----------
    runs
        The runs to order.
    known
        Earlier entries by run key (manifest and journal); their ``wall_time`` is a measure.
    """
    from ekflow.scenes import SCENES

    known = known or {}
    estimates = [SCENES[run.scene].estimated_cost(run.parameters) for run in runs]
    measured = [_wall_time(known.get(run.key)) for run in runs]
    ratios = [seconds / estimate for seconds, estimate in zip(measured, estimates) if seconds and estimate]
    scale = statistics.median(ratios) if ratios else 1.0
    return [
        seconds if seconds is not None else (estimate * scale if estimate is not None else None)
        for seconds, estimate in zip(measured, estimates)
    ]


def costliest_first(runs: Sequence[Run], known: Mapping[str, Mapping[str, Any]] | None = None) -> list[Run]:
    """``runs`` by decreasing :func:`run_costs`; runs of equal or unknown cost keep their order.

    Runs of unknown cost go after those whose cost is known.
    """
    costs = run_costs(runs, known)
    order = sorted(range(len(runs)), key=lambda index: (costs[index] is None, -(costs[index] or 0.0), index))
    return [runs[index] for index in order]


def _wall_time(entry: Mapping[str, Any] | None) -> float | None:
    """A finished run's measured ``wall_time`` (not of a run that failed before it ran)."""
    if not entry or entry.get("status") not in ("ok", "clogged", "diverged"):
        return None
    value = entry.get("wall_time")
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        return None
    return float(value)
