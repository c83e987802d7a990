"""Running a campaign: skip what is done, send the rest to dask, record each run as it ends.

The campaign process (the driver) holds the output folder's lock, submits one task per run
(:func:`ekflow.campaigns.task.execute_run`, dask key ``ekflow-run-<key>-<token>``), and after each run
ends rewrites the manifest and ``campaign.nc``, both atomically. Run files are written by the
workers themselves, so killing the driver loses no finished run; the next ``ekflow run``
finds them and runs only the rest.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence, TextIO

from ekflow.campaigns.collect import campaign_attributes, campaign_dataset, write_campaign_dataset
from ekflow.campaigns.expand import Run, expand_runs
from ekflow.campaigns.report import print_summary, run_line
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.store import (
    FolderLock,
    Layout,
    finished_entries,
    provenance_record,
    read_manifest,
    remove_stale_temporaries,
    write_json_atomically,
    write_text_atomically,
)
from ekflow.campaigns.task import START_TOPIC, execute_run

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
    dashboard_address: str = ":8787",
    poll_interval: float = 0.25,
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
        Where a cluster started here serves its dashboard.
    poll_interval
        Seconds between two looks at the running runs' ``run_timeout``.

    Returns
    -------
    CampaignOutcome

    Raises
    ------
    CampaignError
        The folder is in use by another ``ekflow run`` (:class:`CampaignBusyError`).
    """
    stream = stream or sys.stdout
    start = time.perf_counter()
    runs = expand_runs(campaign)
    layout = Layout(campaign.output)
    with FolderLock(layout):
        remove_stale_temporaries(layout)
        write_text_atomically(layout.campaign_file, campaign.text)
        write_json_atomically(layout.provenance, provenance_record(command, campaign.source))
        finished = {} if force else finished_entries(layout, [run.key for run in runs], read_manifest(layout))
        outcome = CampaignOutcome(runs, {}, skipped=[run.key for run in runs if run.key in finished])
        for run in runs:
            if run.key in finished:
                outcome.entries[run.key] = _entry(run, finished[run.key])
        recorder = _Recorder(layout, campaign, runs, outcome, command)
        todo = [run for run in runs if run.key not in finished]
        if todo or not layout.collected.is_file() or _changed(read_manifest(layout), outcome):
            recorder.save()  # a rerun with nothing to do leaves the files as they are
        if todo:
            with _client(campaign, client, len(todo), dashboard_address, stream) as active:
                _run_all(active, campaign, layout, todo, recorder, command, stream, poll_interval)
    outcome.elapsed = time.perf_counter() - start
    print_summary(campaign, runs, outcome.entries, outcome.skipped, outcome.elapsed, stream)
    print(f"wrote {layout.collected}", file=stream)
    return outcome


@contextlib.contextmanager
def _client(campaign: Campaign, client: Any, runs: int, dashboard_address: str, stream: TextIO) -> Iterator[Any]:
    if client is not None:
        print(f"cluster: given client; dashboard: {client.dashboard_link}", file=stream, flush=True)
        yield client
        return
    from ekflow.campaigns.clusters import campaign_client

    with campaign_client(campaign.cluster, runs, retries=campaign.retries, dashboard_address=dashboard_address) as (
        started,
        description,
    ):
        print(f"cluster: {description}; dashboard: {started.dashboard_link}", file=stream, flush=True)
        yield started


class _Recorder:
    """Keeps the manifest and ``campaign.nc`` in step with the runs' entries."""

    def __init__(self, layout: Layout, campaign: Campaign, runs: Sequence[Run], outcome: CampaignOutcome, command: str):
        self.layout, self.campaign, self.runs, self.outcome = layout, campaign, runs, outcome
        self.command = command
        self.attributes: dict[str, str] | None = None  # asks git: only when first needed

    def record(self, run: Run, summary: dict[str, Any]) -> dict[str, Any]:
        entry = _entry(run, summary)
        self.outcome.entries[run.key] = entry
        self.outcome.computed.append(run.key)
        self.save()
        return entry

    def save(self) -> None:
        entries = [
            self.outcome.entries.get(run.key) or _entry(run, {"status": "pending", "file_written": False})
            for run in self.runs
        ]
        manifest = {"campaign": self.campaign.name, "scene": self.campaign.scene, "updated": time.time(), "runs": entries}
        write_json_atomically(self.layout.manifest, manifest)
        if self.attributes is None:
            self.attributes = campaign_attributes(self.campaign, self.command)
        dataset = campaign_dataset(self.campaign, self.runs, self.outcome.entries, self.attributes)
        write_campaign_dataset(self.layout, dataset)


def _changed(manifest: dict[str, Any] | None, outcome: CampaignOutcome) -> bool:
    """Whether the manifest on disk says anything else than ``outcome`` about the runs."""
    if manifest is None:
        return True
    recorded = [(entry.get("key"), entry.get("status"), entry.get("file_written")) for entry in manifest.get("runs", [])]
    current = [
        (run.key, outcome.entries.get(run.key, {}).get("status", "pending"), outcome.entries.get(run.key, {}).get("file_written", False))
        for run in outcome.runs
    ]
    return recorded != current


def _entry(run: Run, summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "index": run.index,
        "key": run.key,
        "swept": run.swept,
        "status": summary.get("status", "failed"),
        "reason": summary.get("reason", ""),
        "failed_step": summary.get("failed_step"),
        "wall_time": summary.get("wall_time"),
        "path": summary.get("path", ""),
        "file_written": bool(summary.get("file_written", False)),
        "diagnostics": summary.get("diagnostics", {}),
        "variables": summary.get("variables", {}),
    }


def _run_all(
    client: Any,
    campaign: Campaign,
    layout: Layout,
    todo: Sequence[Run],
    recorder: _Recorder,
    command: str,
    stream: TextIO,
    poll_interval: float,
) -> None:
    from distributed import wait

    from ekflow.scenes.progress import ProgressBar

    starts: queue.SimpleQueue = queue.SimpleQueue()
    # The handler runs on the client's event-loop thread: only hand the event over.
    client.subscribe_topic(START_TOPIC, starts.put)
    pending: dict[Any, Run] = {}
    by_key: dict[str, Any] = {}
    # The dask key is the run's content hash plus this invocation's token: a scheduler that
    # still remembers a previous invocation's result (a shared one) must not hand it back
    # for a run that --force asked to compute again.
    invocation = uuid.uuid4().hex[:8]
    for run in todo:
        run_file = layout.run_file(run.key)
        future = client.submit(
            execute_run,
            run.scene,
            run.parameters,
            str(run_file.resolve()),
            layout.relative(run_file),
            command,
            key=f"ekflow-run-{run.key}-{invocation}",
            retries=campaign.retries,
            pure=False,
        )
        pending[future] = run
        by_key[run.key] = future
    running: dict[str, tuple[float, str]] = {}  # key -> (when it started here, its worker)
    total, done = len(todo), 0
    try:
        with ProgressBar(f"campaign {campaign.name}") as progress:
            while pending:
                try:
                    finished, _ = wait(list(pending), timeout=poll_interval, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    finished = set()
                for future in finished:
                    run = pending.pop(future)
                    by_key.pop(run.key, None)
                    running.pop(run.key, None)
                    entry = recorder.record(run, _summary(future))
                    done += 1
                    progress(done / total)
                    if not progress.enabled:
                        print(run_line(run, entry, done, total), file=stream, flush=True)
                while not starts.empty():
                    _, message = starts.get()
                    if message.get("key") in by_key:
                        running[message["key"]] = (time.monotonic(), message.get("worker", ""))
                for key, (started, worker) in list(running.items()):
                    if time.monotonic() - started <= campaign.run_timeout:
                        continue
                    future = by_key.pop(key)
                    run = pending.pop(future)
                    running.pop(key)
                    future.cancel()
                    seconds = f"{campaign.run_timeout:g}"
                    entry = recorder.record(run, {"status": "failed", "reason": f"timeout after {seconds} s"})
                    _restart(client, worker)
                    done += 1
                    progress(done / total)
                    if not progress.enabled:
                        print(run_line(run, entry, done, total), file=stream, flush=True)
    finally:
        client.unsubscribe_topic(START_TOPIC)
        for future in pending:
            future.cancel()


def _summary(future: Any) -> dict[str, Any]:
    """The task's result, or a ``failed`` entry saying why there is none."""
    from distributed import KilledWorker

    from ekflow.scenes.scene import failure_reason

    try:
        return future.result()
    except KilledWorker as error:
        return {"status": "failed", "reason": f"worker lost while running it: {failure_reason(error)}"}
    except Exception as error:  # noqa: BLE001 - one run's error must not stop the others
        return {"status": "failed", "reason": failure_reason(error)}


def _restart(client: Any, worker: str) -> None:
    """Restart the worker of a timed-out run: the only way to stop its compiled loop."""
    if not worker:
        return
    try:
        client.restart_workers([worker], raise_for_error=False)
    except Exception:  # noqa: BLE001 - a worker that cannot restart is the scheduler's to drop
        pass
