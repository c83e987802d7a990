"""The SLURM jobs of a campaign's cluster: which still run, and how the others ended.

A SLURM job that ends (``scancel``, its walltime, a node failure) takes its workers with it,
and no job is submitted in its place: :class:`JobWatch` tells the run loop
(:mod:`ekflow.campaigns.dispatch`) when none of the cluster's jobs is queued or running any
more and no worker is left, so that the runs still waiting end (``failed``, without a file:
the next ``ekflow run`` runs them) instead of waiting for a worker that cannot come. The job's
end state (``CANCELLED``, ``TIMEOUT``) comes from ``squeue --states all``, which knows a job
for ``MinJobAge`` seconds (300 by default) after it ends.
"""

from __future__ import annotations

import os
import subprocess
import time
from typing import Any, Callable

# The SLURM states in which a job may still bring workers (squeue --states all, %T), and the
# one a job shows while its processes are killed, before its final state (CANCELLED, TIMEOUT).
SLURM_LIVE_STATES = ("PENDING", "CONFIGURING", "RUNNING", "RESIZING", "SUSPENDED", "REQUEUED", "REQUEUE_HOLD", "REQUEUE_FED")
SLURM_ENDING = "COMPLETING"
# Seconds a run lost with its SLURM job waits for the job's final state (CANCELLED, TIMEOUT).
LOST_STATE_WAIT = 60.0


def slurm_job_states(job_ids: list[str]) -> dict[str, str]:
    """Each of ``job_ids``' state (``RUNNING``, ``CANCELLED``, ``TIMEOUT``...) as ``squeue`` knows it.

    A job that ``squeue`` no longer knows is left out; when ``squeue`` cannot be run the result
    is empty.
    """
    if not job_ids:
        return {}
    try:
        listed = subprocess.run(
            ["squeue", "--noheader", "--states", "all", "--jobs", ",".join(job_ids), "--format", "%i %T"],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return {}
    states = {}
    for line in listed.stdout.splitlines():
        job, _, state = line.strip().partition(" ")
        if job in job_ids:
            states[job] = state.strip()
    return states


class JobWatch:
    """Whether a campaign's SLURM cluster can still bring a worker; see the module's text.

    Parameters
    ----------
    client
        The campaign's client; only a ``dask_jobqueue`` cluster started here
        (``client.cluster``) is watched, every other one always can.
    interval
        Seconds between two looks at ``squeue``, which happen only while no worker is there.
    """

    def __init__(self, client: Any, interval: float = 2.0) -> None:
        cluster = getattr(client, "cluster", None)
        self.cluster = cluster if hasattr(cluster, "job_cls") else None
        self.interval = interval
        self._last = -interval
        self._last_lost = -interval
        #: Runs lost with their worker's SLURM job, not yet recorded:
        #: ``(deadline, run, summary, job id)``; see :meth:`report_lost`.
        self.lost: list[tuple[float, Any, dict[str, Any], str]] = []

    def names(self, job: str) -> bool:
        """Whether a lost run's reason should name SLURM job ``job`` (not local workers in this process's own job)."""
        return bool(job) and job != os.environ.get("SLURM_JOB_ID", "")

    def add_lost(self, run: Any, summary: dict[str, Any], job: str) -> None:
        """Hold a run lost with its worker in SLURM job ``job`` until :meth:`report_lost` knows how the job ended."""
        self.lost.append((time.monotonic() + LOST_STATE_WAIT, run, summary, job))

    def report_lost(self, on_end: Callable[[Any, dict[str, Any]], None]) -> None:
        """Record each run of :attr:`lost` once its job is no longer ``COMPLETING``, or its deadline passed.

        Its reason then names the job and its state: ``worker lost while running it (SLURM job
        12 TIMEOUT): ...``; ``RUNNING`` when the job goes on and only the worker died.
        """
        now = time.monotonic()
        if not self.lost or now - self._last_lost < self.interval:
            return
        self._last_lost = now
        states = slurm_job_states(sorted({job for _, _, _, job in self.lost}))
        waiting = []
        for deadline, run, summary, job in self.lost:
            state = states.get(job, "ended")
            if state == SLURM_ENDING and now < deadline:
                waiting.append((deadline, run, summary, job))
                continue
            where = f"worker lost while running it (SLURM job {job} {state})"
            on_end(run, {**summary, "reason": summary.get("reason", "").replace("worker lost while running it", where, 1)})
        self.lost = waiting

    def ended(self) -> str | None:
        """``None`` while a worker is there or may come; else which jobs ended how (one line)."""
        if self.cluster is None or self.cluster.scheduler_info.get("workers"):
            return None
        now = time.monotonic()
        if now - self._last < self.interval:
            return None
        self._last = now
        jobs = list(self.cluster.workers.values())
        ids = [getattr(job, "job_id", None) for job in jobs]
        if not jobs or None in ids:  # still being submitted
            return None
        states = slurm_job_states(ids)
        if not states or any(state in SLURM_LIVE_STATES or state == SLURM_ENDING for state in states.values()):
            return None
        return ", ".join(f"SLURM job {job} {states.get(job, 'ended')}" for job in ids)
