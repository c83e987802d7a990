"""The order a campaign's runs are sent in, the costliest first, and how many go in one task.

A campaign ends when its last run does: started last, a long run would keep one worker busy
while the others have nothing left. Each run's cost is its wall time when an earlier
invocation of the campaign measured it (``--force``, or a run done again after a failure),
else the scene's estimate (:meth:`ekflow.scenes.scene.Scene.estimated_cost`) in seconds by
the ratio of measured times to estimates over the runs that have both.

Tiny runs go several to a dask task (:class:`Batcher`), so that what a task costs dask and
the campaign process (a few milliseconds) stays a small share of the work: once the runs that
ended (or an earlier invocation) give a measured ratio of seconds to the scene's estimate, the
next task takes, in order, the runs expected to last less than :data:`BATCH_SECONDS` together,
at most :data:`MAX_BATCH` of them; the tail of a campaign is cut into at least
:data:`BALANCE` tasks per worker thread, so that no worker is left with a long batch at the end.
"""

from __future__ import annotations

import collections
import math
import statistics
from typing import Any, Iterable, Mapping, Sequence

from ekflow.campaigns.expand import Run

#: Seconds of runs' ``wall_time`` in one task, at most.
BATCH_SECONDS = 1.0
#: Runs in one task, at most.
MAX_BATCH = 64
#: The runs left are cut into at least this many tasks per worker thread.
BALANCE = 4
#: Measured ratios (seconds per unit of the scene's estimate) kept: the latest ones.
RATIOS_KEPT = 512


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


class Batcher:
    """The runs still to send, in order, and which of them go together in the next task.

    Parameters
    ----------
    runs
        The runs to do, in the order to send them (:func:`costliest_first`).
    known
        Earlier entries by run key: their measured ``wall_time`` calibrates the estimates.
    batch_seconds
        Seconds of expected ``wall_time`` in one task, at most; 0: one run per task.
    """

    def __init__(
        self, runs: Sequence[Run], known: Mapping[str, Mapping[str, Any]] | None = None, batch_seconds: float = BATCH_SECONDS
    ) -> None:
        from ekflow.scenes import SCENES

        self.pending: collections.deque[Run] = collections.deque(runs)
        self.batch_seconds = batch_seconds
        self._estimates = {run.key: SCENES[run.scene].estimated_cost(run.parameters) for run in runs}
        self._pending_cost = sum(cost for cost in self._estimates.values() if cost)
        self._ratios: collections.deque[float] = collections.deque(maxlen=RATIOS_KEPT)
        self._scale: float | None = None
        self._seconds: collections.deque[float] = collections.deque(maxlen=RATIOS_KEPT)
        known = known or {}
        for run in runs:
            self.observe(run, known.get(run.key))

    def observe(self, run: Run, entry: Mapping[str, Any] | None) -> None:
        """Take ``run``'s measured ``wall_time`` from its summary or entry (an end without one is ignored)."""
        seconds, estimate = _wall_time(entry), self._estimates.get(run.key)
        if seconds is not None:
            self._seconds.append(seconds)
        if seconds is not None and estimate:
            self._ratios.append(seconds / estimate)
            self._scale = None

    def expected(self, run: Run) -> float | None:
        """``run``'s expected ``wall_time`` in seconds; ``None`` before any run of known estimate was measured."""
        estimate, scale = self._estimates.get(run.key), self.scale()
        return None if estimate is None or scale is None else estimate * scale

    def typical(self) -> float | None:
        """The median measured ``wall_time`` of the runs seen so far, estimate or not; ``None`` before any."""
        return statistics.median(self._seconds) if self._seconds else None

    def scale(self) -> float | None:
        """Seconds per unit of the scenes' estimate: the median of the measured ratios."""
        if self._scale is None and self._ratios:
            self._scale = statistics.median(self._ratios)
        return self._scale

    def take(self, threads: int) -> list[Run]:
        """The next task's runs (one, or several tiny ones), taken off :attr:`pending`.

        Parameters
        ----------
        threads
            The cluster's worker threads now, among which the runs left are shared.
        """
        batch = [self._pop()]
        first = self.expected(batch[0])
        if first is None or self.batch_seconds <= 0 or first >= self.batch_seconds / 2:
            return batch
        scale = self.scale() or 0.0
        target = min(self.batch_seconds, (first + scale * self._pending_cost) / (BALANCE * max(1, threads)))
        total = first
        while self.pending and len(batch) < MAX_BATCH:
            seconds = self.expected(self.pending[0])
            if seconds is None or total + seconds > target:
                break
            batch.append(self._pop())
            total += seconds
        return batch

    def put_back(self, runs: Iterable[Run]) -> None:
        """Send ``runs`` again next, in their order (they lost their place: a worker died)."""
        for run in reversed(list(runs)):
            self.pending.appendleft(run)
            self._pending_cost += self._estimates.get(run.key) or 0.0

    def _pop(self) -> Run:
        run = self.pending.popleft()
        self._pending_cost -= self._estimates.get(run.key) or 0.0
        return run
