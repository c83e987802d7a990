"""Running a campaign: skip what is done, send the rest to dask, record each run as it ends.

The campaign process (the driver) holds the output folder's lock, checks every run file it
would skip (:func:`ekflow.campaigns.records.inspect_folder`: a corrupt one is reported and
run again), sends the rest to dask (:mod:`ekflow.campaigns.dispatch`), and appends each run's
entry to the journal as it ends: a cost per run that does not grow with the campaign.
``campaign.nc`` and ``manifest.json`` are written once, when the invocation ends, however it
ends (also on Ctrl-C or an error), and only if something changed. Run files are written by
the workers themselves (``output_mode`` shared), or by the driver from the dataset a worker
returns (``driver``: no worker needs to see the output folder), in both cases before the run's
journal line; so killing the driver loses no stored run, and the next ``ekflow run`` finds them
and runs only the rest.

Throughput: a cluster started here starts on a thread of its own while the folder is
checked, when every run is to be done (a new folder, or ``--force``); its workers are warmed
up before the first run (:mod:`ekflow.campaigns.warmup`), the runs are sent the costliest
first, tiny ones several to a task (:mod:`ekflow.campaigns.schedule`), and what ``campaign.nc``
needs is imported on a thread while they go (:func:`_load_writer_meanwhile`).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Collection, Iterator, Sequence, TextIO

from ekflow.campaigns.bounds import check_resources
from ekflow.campaigns.collect import campaign_attributes, collected_is_current, load_writer, run_entry, write_results
from ekflow.campaigns.dispatch import dispatch
from ekflow.campaigns.errors import ClusterError
from ekflow.campaigns.expand import Run, expand_runs
from ekflow.campaigns.paths import check_output_owned
from ekflow.campaigns.records import Journal, inspect_folder, known_entries
from ekflow.campaigns.report import print_summary, run_line
from ekflow.campaigns.schedule import BATCH_SECONDS, costliest_first
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.store import (
    FolderLock,
    Layout,
    provenance_record,
    read_manifest,
    remove_stale_temporaries,
    store_returned_file,
    write_json_atomically,
    write_text_atomically,
)
from ekflow.campaigns.task import execute_run

EXIT_FAILED = 1
EXIT_DIVERGED = 3


@dataclass
class CampaignOutcome:
    """What one ``ekflow run`` did.

    Parameters
    ----------
    runs
        Every run of the campaign.
    entries
        Every run's manifest entry by key.
    skipped
        Keys of runs finished before (not run again).
    computed
        Keys of runs this invocation ran (ended in any status).
    elapsed
        Seconds the invocation took.
    """

    runs: list[Run]
    entries: dict[str, dict[str, Any]]
    skipped: list[str] = field(default_factory=list)
    computed: list[str] = field(default_factory=list)
    elapsed: float = 0.0

    def statuses(self) -> dict[str, str]:
        """Each run's status by key (``pending`` for one that never ended)."""
        return {run.key: self.entries.get(run.key, {}).get("status", "pending") for run in self.runs}

    def exit_code(self) -> int:
        """0 when every run is ok (or clogged: a discharge's physical end); 1 when any failed (or never ended); 3 when any diverged."""
        statuses = set(self.statuses().values())
        if statuses - {"ok", "clogged", "diverged"}:
            return EXIT_FAILED
        return EXIT_DIVERGED if "diverged" in statuses else 0


def run_campaign(
    campaign: Campaign,
    *,
    force: bool = False,
    command: str = "ekflow run",
    client: Any = None,
    stream: TextIO | None = None,
    dashboard_address: str | None = None,
    poll_interval: float = 0.25,
    task: Callable[..., dict[str, Any]] = execute_run,
    only: Collection[str] | None = None,
    batch_seconds: float = BATCH_SECONDS,
) -> CampaignOutcome:
    """Run every run of ``campaign`` that is not done yet, into ``campaign.output``.

    Parameters
    ----------
    campaign
        A validated campaign (:func:`ekflow.campaigns.schema.load_campaign`).
    force
        Run every run again, even those with a result file.
    command
        The command line recorded in the provenance and the files.
    client
        An existing ``distributed.Client`` to use instead of starting ``campaign.cluster``
        (tests share one); it is left running.
    stream
        Where the dashboard link, the progress lines and the summary go (default stdout).
    dashboard_address
        Where a cluster started here serves its dashboard (default: port 8787 on
        ``cluster.host``, which is 127.0.0.1 unless the campaign says otherwise).
    poll_interval
        Seconds between two looks at the running runs' ``run_timeout``.
    task
        The function each run is on a worker (:func:`ekflow.campaigns.task.execute_run`).
    only
        Keys of the runs to consider (``ekflow run --only``, ``--failed``); ``force`` then
        runs these again, and the others are left as they are. ``None``: every run.
    batch_seconds
        Expected ``wall_time`` of one task's tiny runs, at most
        (:class:`ekflow.campaigns.schedule.Batcher`); 0: one run per task.

    Returns
    -------
    CampaignOutcome

    Raises
    ------
    CampaignError
        Before anything is written: a run too large for a worker's memory, an output folder
        that is not a campaign's; or the folder is in use by another ``ekflow run``
        (:class:`CampaignBusyError`).
    ClusterError
        The cluster could not be started or reached (the runs already done are kept).
    OSError
        A file could not be written (a full disk, a read-only folder).
    """
    stream = stream or sys.stdout
    start = time.perf_counter()
    runs = expand_runs(campaign)
    check_resources(campaign, runs)
    layout = Layout(campaign.output)
    check_output_owned(layout.root)
    with FolderLock(layout), contextlib.ExitStack() as cluster:
        early = None
        fresh = force or not (layout.manifest.exists() or layout.journal.exists())
        # a local cluster only: SLURMCluster sets signal handlers, which only the main thread may
        if client is None and campaign.cluster.kind == "local" and fresh:
            early = cluster.enter_context(_started_early(campaign, len(runs), dashboard_address))
        if not layout.marker.is_file():
            write_text_atomically(layout.marker, f"ekflow campaign {campaign.name}\n")
        remove_stale_temporaries(layout)
        write_text_atomically(layout.campaign_file, campaign.text)
        write_json_atomically(layout.provenance, provenance_record(command, campaign.source))
        token = uuid.uuid4().hex
        write_text_atomically(layout.probe, token + "\n")
        output = {"mode": campaign.output_mode, "probe": str(layout.probe.resolve()), "token": token}
        journal_was_there = layout.journal.is_file()
        known = known_entries(layout, warn=stream)
        state = inspect_folder(layout, [run.key for run in runs], known)
        for run in runs:
            if run.key in state.problems:
                print(f"run {run.index} ({run.label()}): {state.problems[run.key]}; running it again", file=stream)
        selected = set(only) if only is not None else {run.key for run in runs}
        finished = {key: entry for key, entry in state.finished.items() if not (force and key in selected)}
        outcome = CampaignOutcome(runs, {}, skipped=[run.key for run in runs if run.key in finished])
        for run in runs:
            if run.key in finished:
                outcome.entries[run.key] = run_entry(run, finished[run.key])
            elif run.key in state.unfinished and not force:
                outcome.entries[run.key] = run_entry(run, {**state.unfinished[run.key], "file_written": False})
        todo = [run for run in runs if run.key not in finished and run.key in selected]
        changed = bool(todo or state.discovered or state.problems or journal_was_there)
        recorder = _Recorder(layout, outcome, stream, f"campaign {campaign.name}")
        recorder.total = len(todo)
        loading = None
        try:
            if todo:
                with _client(campaign, client, len(todo), dashboard_address, stream, early) as active:
                    with _warmed_up(active, todo, task, stream, keep=client is None and campaign.cluster.kind != "address"):
                        loading = _load_writer_meanwhile()
                        ordered = costliest_first(todo, known)
                        dispatch(
                            active, campaign, layout, ordered, recorder.record, command, poll_interval, task, output,
                            known=known, batch_seconds=batch_seconds,
                        )
        finally:
            recorder.close()
            layout.probe.unlink(missing_ok=True)
            if loading is not None:
                loading.join()
            written = _write_results_if_needed(layout, campaign, runs, outcome, command, changed)
    outcome.elapsed = time.perf_counter() - start
    print_summary(campaign, runs, outcome.entries, outcome.skipped, outcome.elapsed, stream)
    print(f"wrote {layout.collected}" if written else f"{layout.collected} is up to date", file=stream)
    return outcome


def _write_results_if_needed(
    layout: Layout, campaign: Campaign, runs: Sequence[Run], outcome: CampaignOutcome, command: str, changed: bool
) -> bool:
    """campaign.nc and the manifest, unless nothing changed and both are intact; the journal then goes."""
    if not changed:
        try:
            current = collected_is_current(layout, read_manifest(layout))
        except ValueError:
            current = False
        if current:
            return False
    write_results(layout, campaign, runs, outcome.entries, campaign_attributes(campaign, command))
    layout.journal.unlink(missing_ok=True)  # the manifest now holds every line of it
    return True


def _load_writer_meanwhile() -> threading.Thread:
    """:func:`ekflow.campaigns.collect.load_writer` on a thread of its own, started now.

    Started once the workers are warm: any earlier, these imports would take the campaign
    process's core from its cluster's start; while the runs go they take a share of the
    runs' cores instead of adding their whole time to the campaign's end. An error there is
    left for :func:`write_results` to raise.
    """

    def load() -> None:
        try:
            load_writer()
        except Exception:  # noqa: BLE001 - write_results meets it again and says it
            pass

    thread = threading.Thread(target=load, name="ekflow-load-writer", daemon=True)
    thread.start()
    return thread


@contextlib.contextmanager
def _started_early(campaign: Campaign, runs: int, dashboard_address: str | None) -> Iterator[Any]:
    """The campaign's cluster, starting on a thread of its own (:class:`ClusterStart`), closed on exit."""
    from ekflow.campaigns.clusters import ClusterStart, quiet_shutdown

    start = ClusterStart(campaign.cluster, runs, retries=campaign.retries, dashboard_address=dashboard_address)
    try:
        yield start
    except BaseException:
        quiet_shutdown()
        raise
    finally:
        start.close()


@contextlib.contextmanager
def _warmed_up(client: Any, todo: Sequence[Run], task: Callable[..., dict[str, Any]], stream: TextIO, keep: bool) -> Iterator[None]:
    """The workers warmed up for the runs' scenes (not for another task: a benchmark's own).

    ``keep``: the cluster is this campaign's own; another's (a given client, a scheduler's
    address) has the warm-up plugin taken off again at the end.
    """
    from ekflow.campaigns.warmup import forget_workers, prepare_workers, warmup_plan

    registered = prepare_workers(client, warmup_plan(todo) if task is execute_run else [], stream)
    try:
        yield
    finally:
        if registered and not keep and client.status == "running":  # a client that lost its scheduler would wait for it
            forget_workers(client)


@contextlib.contextmanager
def _client(
    campaign: Campaign, client: Any, runs: int, dashboard_address: str | None, stream: TextIO, early: Any = None
) -> Iterator[Any]:
    if client is not None:
        print(f"cluster: given client; dashboard: {client.dashboard_link}", file=stream, flush=True)
        yield client
        return
    from ekflow.campaigns.clusters import campaign_client
    from ekflow.scenes.scene import failure_reason

    if campaign.cluster.kind == "address":
        print(
            f"warning: cluster.address: the scheduler at {campaign.cluster.address} is trusted code: what it sends "
            "back is unpickled here and can run anything as you; use only a scheduler you run or trust",
            file=sys.stderr,
            flush=True,
        )
    with contextlib.ExitStack() as stack:
        try:
            if early is not None:
                started, description = early.result()
            else:
                started, description = stack.enter_context(
                    campaign_client(campaign.cluster, runs, retries=campaign.retries, dashboard_address=dashboard_address)
                )
        except Exception as error:  # noqa: BLE001 - dask, SLURM and the network fail in many types
            raise ClusterError(f"cluster: cannot start or reach it: {failure_reason(error)}") from None
        print(f"cluster: {description}; dashboard: {started.dashboard_link}", file=stream, flush=True)
        yield started


class _Recorder:
    """Each run's end: its file when the worker returned it, its entry in the outcome, one journal line, one progress line."""

    def __init__(self, layout: Layout, outcome: CampaignOutcome, stream: TextIO, label: str):
        from ekflow.scenes.progress import ProgressBar

        self.layout, self.outcome, self.stream = layout, outcome, stream
        self.journal = Journal(layout)
        self.total = len(outcome.runs) - len(outcome.skipped)
        self.done = 0
        self.progress = ProgressBar(label).__enter__()

    def record(self, run: Run, summary: dict[str, Any]) -> None:
        entry = run_entry(run, store_returned_file(self.layout, run.key, summary))
        self.journal.append(entry)
        self.outcome.entries[run.key] = entry
        self.outcome.computed.append(run.key)
        self.done += 1
        # one line per run as it ends, on a terminal too: there above the bar, drawn again below
        self.progress.clear()
        print(run_line(run, entry, self.done, self.total), file=self.stream, flush=True)
        self.progress(self.done / max(1, self.total))

    def close(self) -> None:
        self.progress.__exit__(None, None, None)
        self.journal.close()
