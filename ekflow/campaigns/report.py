"""What the campaign commands print: the expanded runs, the summary table, a folder's status."""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence, TextIO

from ekflow.campaigns.expand import Run
from ekflow.campaigns.schema import Campaign
from ekflow.scenes.scene import RESULT_STATUSES

SUMMARY_ROWS = ("ok", "clogged", "diverged", "failed", "skipped")
# At most this many runs that did not end ok are listed one by one; the rest are counted.
LISTED_PROBLEMS = 20


def print_runs(campaign: Campaign, runs: Sequence[Run], stream: TextIO) -> None:
    """``ekflow validate``: the campaign in one line, then one line per run."""
    fixed = " ".join(f"{name}={value}" for name, value in campaign.parameters.items())
    print(
        f"campaign {campaign.name}: scene {campaign.scene}, {len(runs)} runs -> {campaign.output}"
        + (f"; fixed {fixed}" if fixed else ""),
        file=stream,
    )
    width = len(str(len(runs) - 1))
    for run in runs:
        print(f"  {run.index:>{width}}  {run.key}  {run.label()}", file=stream)


def run_line(run: Run, entry: dict[str, Any], done: int, total: int) -> str:
    """``[3/8] Re=0.02 scheme=implicit1: ok in 1.21 s`` (and where and why, when not ok)."""
    text = f"[{done}/{total}] {run.label()}: {entry['status']}"
    if entry.get("failed_step") is not None and entry["status"] == "diverged":
        text += f" at step {entry['failed_step']}"
    wall_time = entry.get("wall_time")
    if wall_time is not None and math.isfinite(wall_time):
        text += f" in {wall_time:.2f} s"
    if entry["status"] != "ok" and entry.get("reason"):
        text += f": {entry['reason']}"
    return text


def print_summary(
    campaign: Campaign,
    runs: Sequence[Run],
    entries: dict[str, dict[str, Any]],
    skipped: Iterable[str],
    elapsed: float,
    stream: TextIO,
) -> None:
    """The table at the end of ``ekflow run``: runs and run time per outcome, then problems.

    Parameters
    ----------
    campaign, runs
        The campaign and its runs.
    entries
        Every run's manifest entry by key.
    skipped
        Keys of runs finished before this invocation (not run again).
    elapsed
        Seconds this invocation took.
    """
    skipped = set(skipped)
    counts = {row: 0 for row in SUMMARY_ROWS}
    times = {row: 0.0 for row in SUMMARY_ROWS}
    for run in runs:
        entry = entries.get(run.key, {"status": "pending"})  # pending: not run (interrupted, or not selected)
        row = "skipped" if run.key in skipped else entry["status"]
        if row not in counts:  # pending: the campaign was interrupted
            counts[row], times[row] = 0, 0.0
        counts[row] += 1
        wall_time = entry.get("wall_time")
        if wall_time is not None and math.isfinite(wall_time):
            times[row] += wall_time
    print(f"campaign {campaign.name}: {len(runs)} runs in {elapsed:.1f} s, output {campaign.output}", file=stream)
    print(f"  {'status':<10}{'runs':>6}{'run time (s)':>14}", file=stream)
    for row, count in counts.items():
        if row == "clogged" and not count:
            continue  # a status of discharge scenes only
        print(f"  {row:<10}{count:>6}{times[row]:>14.2f}", file=stream)
    # a clogged discharge is a result, not a problem to list
    problems = [run for run in runs if run.key not in skipped and entries.get(run.key, {}).get("status") not in RESULT_STATUSES]
    for run in problems[:LISTED_PROBLEMS]:
        entry = entries.get(run.key, {"status": "pending"})
        where = f" at step {entry['failed_step']}" if entry.get("failed_step") is not None else ""
        print(f"  run {run.index} ({run.label()}): {entry['status']}{where}: {entry.get('reason') or 'no reason'}", file=stream)
    if len(problems) > LISTED_PROBLEMS:
        print(f"  ... and {len(problems) - LISTED_PROBLEMS} more (ekflow status {campaign.output})", file=stream)


def print_status(status: Any, holder: str | None, output: str, stream: TextIO) -> None:
    """``ekflow status OUTPUT``: counts per status, whether a run is going on, the problems.

    Parameters
    ----------
    status
        :class:`ekflow.campaigns.collect.FolderStatus`.
    holder
        ``pid N on host H`` of the ``ekflow run`` holding the folder's lock, or ``None``.
    """
    counts: dict[str, int] = {}
    for run in status.runs:
        state = "corrupt" if run.key in status.problems else status.entries.get(run.key, {}).get("status", "pending")
        counts[state] = counts.get(state, 0) + 1
    state = f"running ({holder})" if holder else "not running"
    summary = ", ".join(f"{count} {name}" for name, count in sorted(counts.items()))
    print(f"campaign {status.campaign.name} in {output}: {len(status.runs)} runs, {summary or 'none'}; {state}", file=stream)
    listed = 0
    for run in status.runs:
        entry = status.entries.get(run.key, {"status": "pending"})
        if run.key in status.problems:
            line = f"  run {run.index} ({run.label()}): corrupt: {status.problems[run.key]}; 'ekflow run' computes it again"
        elif entry["status"] in ("ok", "pending"):
            continue
        else:
            where = f" at step {entry['failed_step']}" if entry.get("failed_step") is not None else ""
            line = f"  run {run.index} ({run.label()}): {entry['status']}{where}: {entry.get('reason') or 'no reason'}"
        listed += 1
        if listed <= LISTED_PROBLEMS:
            print(line, file=stream)
    if listed > LISTED_PROBLEMS:
        print(f"  ... and {listed - LISTED_PROBLEMS} more", file=stream)
