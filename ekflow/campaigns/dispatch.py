"""Sending a campaign's runs to dask and taking their ends back.

Each task is one run (:func:`ekflow.campaigns.task.execute_run`), or several tiny ones one
after another (:func:`ekflow.campaigns.task.execute_batch`, grouped by
:class:`ekflow.campaigns.schedule.Batcher`). The worker announces when it begins executing
each run and when the run itself starts, after the imports
(:data:`~ekflow.campaigns.task.START_TOPIC`), which is how the driver knows which runs were
really executing, and since when:

- a run past ``run_timeout`` is failed, and its worker restarted (the only way to stop a
  compiled loop);
- a run that dask gives up on because its worker died (``KilledWorker``) is failed only if it
  had begun; one that was merely queued on that worker, or on the restarted one, goes back
  to the queue (at most :data:`MAX_REQUEUES` times), whatever ``retries`` says;
- of a batch that ends so (a timeout, a lost worker), the run that was executing is failed;
  the runs that ended before it are recorded from the files they wrote in this invocation
  (or sent again, when their file is not in the output folder: ``output_mode`` driver), and
  those it had not reached go back to the queue;
- when the client loses its scheduler (killed, or its machine gone), the campaign stops with a
  one-line :class:`~ekflow.campaigns.errors.ClusterError`: the finished runs are kept and
  the rest are not recorded, so the next ``ekflow run`` runs them;
- when a SLURM cluster has no worker left and none can come (every job ended:
  :class:`~ekflow.campaigns.slurm_jobs.JobWatch`), the runs still waiting end ``failed``, saying
  which jobs ended how; a run lost with its worker names the SLURM job and its state.

The runs are sent in the order given (the campaign puts the costliest first), one task per
worker thread at a time, and one more per thread while the next run is expected to be short
(:func:`_in_flight`); a run's end is reported after its worker's next task is sent. Each
has a dask priority that keeps that order in the scheduler's queue, and is named for the
dashboard by its (first) run's scene and swept values (:func:`task_name`). Sending them as
workers free up, rather than all at once, is what lets a task's size follow the run times
measured so far, and keeps the longest-first order a list schedule: dask places a task on a
worker when it arrives, weighing every run's task as the same unknown duration, and does not
soon move one waiting behind a long run to a worker that has gone idle. A queued task saves a
short run the round trip to the campaign process; behind a long run it can cost the campaign
that run's length.

The loop's cost per run is constant: each future puts itself on a queue when it is done
(``add_done_callback``), rather than the driver asking all pending futures again each time.
"""

from __future__ import annotations

import queue
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from ekflow.campaigns.errors import ClusterError
from ekflow.campaigns.expand import Run
from ekflow.campaigns.schedule import BATCH_SECONDS, Batcher
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.slurm_jobs import JobWatch
from ekflow.campaigns.store import Layout
from ekflow.campaigns.task import START_TOPIC, execute_batch, execute_run

# A run that never started can lose its place this many times (workers dying around it).
MAX_REQUEUES = 3
# Characters of a task's name on the dashboard.
MAX_NAME = 80
# How often the cluster's worker threads are counted.
THREADS_REFRESH = 1.0
# Seconds: runs expected shorter wait queued on a worker behind its running task (the bound
# under which runs also go several to a task at the default schedule.BATCH_SECONDS).
QUEUED_BELOW = BATCH_SECONDS / 2


@dataclass
class _Attempt:
    runs: list[Run]
    future: Any
    batch: bool = False
    began: list[str] = field(default_factory=list)  # run keys, in the order they began
    started: float | None = None  # when the run executing now started (after its imports)
    worker: str = ""
    slurm_job: str = ""

    @property
    def current(self) -> str | None:
        """The key of the run executing now, or last: the one a timeout or a lost worker hit."""
        return self.began[-1] if self.began else None


def dispatch(
    client: Any,
    campaign: Campaign,
    layout: Layout,
    todo: Sequence[Run],
    on_end: Callable[[Run, dict[str, Any]], None],
    command: str,
    poll_interval: float,
    task: Callable[..., dict[str, Any]] = execute_run,
    output: dict[str, str] | None = None,
    known: Mapping[str, Mapping[str, Any]] | None = None,
    batch_seconds: float = BATCH_SECONDS,
) -> None:
    """Run ``todo`` on ``client``; call ``on_end(run, summary)`` once for each, as it ends.

    Parameters
    ----------
    client
        A connected ``distributed.Client``.
    campaign, layout
        The campaign (``retries``, ``run_timeout``) and its output folder.
    todo
        The runs to do, in the order to send them.
    on_end
        Called on this thread with the run and its summary (a manifest entry's fields).
    command
        The command line recorded in the run files.
    poll_interval
        Seconds between two looks at the running runs' ``run_timeout``.
    task
        The function each run is (the benchmark of the driver's own cost gives a trivial one).
    output
        Where the run files are written, passed to ``task`` as ``output``
        (:func:`ekflow.campaigns.task.execute_run`); ``None``: not passed.
    known
        Earlier entries by run key, whose measured ``wall_time`` sizes the first batches.
    batch_seconds
        Expected ``wall_time`` of one task's runs, at most (:class:`Batcher`); 0: one run per task.
    """
    ended: queue.SimpleQueue = queue.SimpleQueue()
    starts: queue.SimpleQueue = queue.SimpleQueue()
    jobs = JobWatch(client)
    # The handler runs on the client's event-loop thread: only hand the event over.
    client.subscribe_topic(START_TOPIC, starts.put)
    # The dask key is the run's content hash plus this invocation's token and the task's
    # number: a scheduler that still remembers a previous result (a shared one) must not hand
    # it back for a run that --force asked to compute again.
    invocation = uuid.uuid4().hex[:8]
    attempts: dict[str, _Attempt] = {}
    requeued: dict[str, int] = {}
    batcher = Batcher(todo, known, batch_seconds)
    threads = _Threads(client)
    sent = 0
    since = _invocation_start(layout)

    def submit(runs: list[Run]) -> None:
        nonlocal sent
        sent += 1
        # the task's number first: the dashboard's name stops at a word that is not all letters
        name = task_name(runs[0]) + (f" +{len(runs) - 1}" if len(runs) > 1 else "")
        key = f"{name}-{sent}-{runs[0].key}-{invocation}"
        options = {"key": key, "retries": campaign.retries, "priority": len(todo) - sent, "pure": False}
        output_option = {} if output is None else {"output": output}
        if len(runs) == 1:
            run = runs[0]
            run_file = layout.run_file(run.key)
            future = client.submit(
                task, run.scene, run.parameters, str(run_file.resolve()), layout.relative(run_file), command,
                **output_option, **options,
            )
        else:
            items = [(run.scene, run.parameters, str(layout.run_file(run.key).resolve()), layout.relative(layout.run_file(run.key)))
                     for run in runs]
            future = client.submit(execute_batch, task, items, command, **output_option, **options)
        attempts[key] = _Attempt(runs, future, batch=len(runs) > 1)
        future.add_done_callback(ended.put)

    # A run's end is reported (on_end: the journal, the progress line) after the next tasks
    # are sent, so that its worker's next run does not wait for that.
    ends: list[tuple[Run, dict[str, Any]]] = []
    tasks_ended = 0

    def record(run: Run, summary: dict[str, Any]) -> None:
        batcher.observe(run, summary)
        ends.append((run, summary))

    def report() -> None:
        while ends:
            on_end(*ends.pop(0))

    def requeue(runs: list[Run], summary: dict[str, Any]) -> None:
        """Send ``runs`` again, each that may; record the others with ``summary``."""
        again = []
        for run in runs:
            if requeued.get(run.key, 0) < MAX_REQUEUES:
                requeued[run.key] = requeued.get(run.key, 0) + 1
                again.append(run)
            else:
                record(run, summary)
        batcher.put_back(again)

    def fill() -> None:
        while batcher.pending:
            expected = batcher.expected(batcher.pending[0])
            if len(attempts) >= _in_flight(threads.count(), batcher.typical() if expected is None else expected, tasks_ended):
                return
            submit(batcher.take(threads.count()))

    try:
        fill()
        while attempts or batcher.pending or jobs.lost:
            finished = _next_ended(ended, poll_interval)
            _take_starts(starts, attempts)  # after the wait: a run's start precedes its end
            for future in finished:
                attempt = attempts.pop(future.key, None)
                if attempt is None:  # cancelled after its timeout, already recorded
                    continue
                tasks_ended += 1
                gone = _scheduler_lost(future)
                if gone is not None:
                    from ekflow.campaigns.clusters import quiet_shutdown

                    quiet_shutdown()  # dask logs its failed reconnection with a traceback
                    others = len(batcher.pending) + sum(len(other.runs) for other in attempts.values())
                    raise ClusterError(
                        f"cluster: the scheduler was lost ({gone}); the finished runs are kept, and the next "
                        f"'ekflow run' runs the {others + len(attempt.runs)} others"
                    )
                summaries, (failure, lost) = _summaries(future, len(attempt.runs))
                if summaries is not None:
                    for run, summary in zip(attempt.runs, summaries):
                        record(run, summary)
                    continue
                hit = _salvage(attempt, layout, since, record, requeue, failure)
                if hit is None:
                    continue
                if lost and attempt.current is None and requeued.get(hit.key, 0) < MAX_REQUEUES:
                    requeue([hit], failure)
                    continue
                if lost and jobs.names(attempt.slurm_job):  # recorded once SLURM says how the job ended
                    jobs.add_lost(hit, failure, attempt.slurm_job)
                    continue
                record(hit, failure)
            _time_out(client, campaign, attempts, layout, since, record, requeue)
            jobs.report_lost(on_end)
            gone = jobs.ended() if attempts or batcher.pending else None
            if gone is not None:
                report()
                _end_waiting(attempts, batcher, on_end, gone)
            fill()
            report()
    finally:
        try:
            report()
        finally:
            client.unsubscribe_topic(START_TOPIC)
        for attempt in attempts.values():
            attempt.future.cancel()


def task_name(run: Run) -> str:
    """``ek_corners zeta=−4 Re=1``: what the dashboard shows for the run's task.

    The dashboard names a task by its key up to the first ``-`` followed by a word that is not
    all letters; a minus sign (U+2212) stands for the hyphen so that negative values stay in.
    """
    label = f"{run.scene} {run.label()}".strip().replace("-", "\u2212")
    return label if len(label) <= MAX_NAME else label[: MAX_NAME - 1] + "\u2026"


def _next_ended(ended: queue.SimpleQueue, timeout: float) -> list[Any]:
    """The futures done now, waiting up to ``timeout`` for the first."""
    try:
        finished = [ended.get(timeout=timeout)]
    except queue.Empty:
        return []
    while True:
        try:
            finished.append(ended.get_nowait())
        except queue.Empty:
            return finished


def _take_starts(starts: queue.SimpleQueue, attempts: dict[str, _Attempt]) -> None:
    while True:
        try:
            _, message = starts.get_nowait()
        except queue.Empty:
            return
        attempt = attempts.get(message.get("task", ""))
        if attempt is None:
            continue
        key = message.get("key", "")
        if message.get("phase") == "begin" or key != attempt.current:
            attempt.began.append(key)
            attempt.started = None
        attempt.worker = message.get("worker", "")
        attempt.slurm_job = message.get("slurm_job") or ""
        if message.get("phase") == "start" and key == attempt.current:
            attempt.started = time.monotonic()


def _time_out(
    client: Any,
    campaign: Campaign,
    attempts: dict[str, _Attempt],
    layout: Layout,
    since: int | None,
    record: Callable[[Run, dict[str, Any]], None],
    requeue: Callable[[list[Run], dict[str, Any]], None],
) -> None:
    now = time.monotonic()
    expired = [key for key, attempt in attempts.items() if attempt.started is not None and now - attempt.started > campaign.run_timeout]
    for key in expired:
        attempt = attempts.pop(key)
        attempt.future.cancel()
        failure = {"status": "failed", "reason": f"timeout after {campaign.run_timeout:g} s"}
        hit = _salvage(attempt, layout, since, record, requeue, failure)
        if hit is not None:
            record(hit, failure)
        _restart(client, attempt.worker)


def _salvage(
    attempt: _Attempt,
    layout: Layout,
    since: int | None,
    record: Callable[[Run, dict[str, Any]], None],
    requeue: Callable[[list[Run], dict[str, Any]], None],
    failure: dict[str, Any],
) -> Run | None:
    """What is left of an attempt that ended without its result (a timeout, a lost worker, an error).

    A single run is returned, for the caller to record or send again. Of a batch, each run
    whose file this invocation wrote is recorded from it; the others that ended before the
    run executing last are sent again (their result went with the task), as are those not
    reached; the run executing last is returned (``None`` when it had written its file).
    """
    if not attempt.batch:
        return attempt.runs[0]
    current = attempt.current
    hit = next((run for run in attempt.runs if run.key == current), None) if current is not None else None
    begun = set(attempt.began)
    again = []
    for run in attempt.runs:
        if run.key in begun:
            summary = _written_in_invocation(layout, run, since)
            if summary is not None:
                record(run, summary)
                if run is hit:
                    hit = None
                continue
        if run is not hit:
            again.append(run)
    if current is None:  # nothing began: the caller decides on the first run, the others go again
        hit, again = again[0], again[1:]
    requeue(again, failure)
    return hit


def _written_in_invocation(layout: Layout, run: Run, since: int | None) -> dict[str, Any] | None:
    from ekflow.campaigns.task import written_since

    path = layout.run_file(run.key)
    return written_since(path, layout.relative(path), since)


def _invocation_start(layout: Layout) -> int | None:
    """When this invocation began, on the output folder's clock: its probe file's mtime (ns)."""
    try:
        return layout.probe.stat().st_mtime_ns
    except OSError:
        return None


class _Threads:
    """The cluster's worker threads, as the client last heard from its scheduler.

    The client refreshes its cluster totals itself (every
    ``distributed.client.scheduler-info-interval``); asking the scheduler here would block for
    the client's whole reconnection timeout when it is lost. Without those totals (another
    version of distributed) it asks, at most every :data:`THREADS_REFRESH` seconds, and only
    while the client is connected.
    """

    def __init__(self, client: Any) -> None:
        self.client = client
        self._count = 0
        self._asked = -THREADS_REFRESH

    def count(self) -> int:
        identity = getattr(self.client, "_scheduler_identity", None)
        total = identity.get("total_threads") if isinstance(identity, Mapping) else None
        if isinstance(total, int):
            return total
        now = time.monotonic()
        if now - self._asked >= THREADS_REFRESH and getattr(self.client, "status", "") == "running":
            self._asked = now
            try:
                self._count = sum(self.client.nthreads(callback_timeout=THREADS_REFRESH).values())
            except Exception:  # noqa: BLE001 - a lost scheduler is noticed by the futures
                pass
        return self._count


def _in_flight(threads: int, next_run_seconds: float | None, tasks_ended: int) -> int:
    """Tasks sent at a time: one per worker thread, two while the next run is expected to take
    less than :data:`QUEUED_BELOW`.

    Before any task has ended nothing is measured, and one per thread is sent: a second task
    queued behind a long first run stays on that busy worker while another goes idle. Once
    tasks have ended without a measured time (a task reporting no ``wall_time``), two per
    thread. A SLURM cluster whose workers have not come yet counts as one thread.
    """
    if next_run_seconds is None:
        per_thread = 2 if tasks_ended else 1
    else:
        per_thread = 2 if next_run_seconds < QUEUED_BELOW else 1
    return per_thread * max(1, threads)


def _scheduler_lost(future: Any) -> str | None:
    """dask's reason when ``future`` was cancelled because the client lost its scheduler, else None."""
    from distributed.client import FutureCancelledError

    if future.status != "cancelled":
        return None
    try:
        future.result()
    except FutureCancelledError as error:
        return error.reason if "scheduler" in str(error.reason) else None
    except Exception:  # noqa: BLE001 - any other end is the run's own
        return None
    return None


def _summaries(future: Any, runs: int) -> tuple[list[dict[str, Any]] | None, tuple[dict[str, Any], bool]]:
    """The task's summaries (one per run), or ``None`` and a ``failed`` summary saying why there are none,
    with whether its worker died."""
    from distributed import KilledWorker

    from ekflow.scenes.scene import failure_reason

    try:
        result = future.result()
    except KilledWorker as error:
        return None, ({"status": "failed", "reason": f"worker lost while running it: {failure_reason(error)}"}, True)
    except Exception as error:  # noqa: BLE001 - one run's error must not stop the others
        return None, ({"status": "failed", "reason": failure_reason(error)}, False)
    return ([result] if runs == 1 and isinstance(result, dict) else list(result)), ({}, False)


def _restart(client: Any, worker: str) -> None:
    """Restart the worker of a timed-out run: the only way to stop its compiled loop."""
    if not worker:
        return
    try:
        client.restart_workers([worker], raise_for_error=False)
    except Exception:  # noqa: BLE001 - a worker that cannot restart is the scheduler's to drop
        pass


def _end_waiting(
    attempts: dict[str, _Attempt], batcher: Batcher, on_end: Callable[[Run, dict[str, Any]], None], ended: str
) -> None:
    """End every run still waiting: no worker is left to run it (``ended``: which jobs ended how)."""
    for key in list(attempts):
        attempt = attempts.pop(key)
        attempt.future.cancel()
        for run in attempt.runs:
            where = "its worker was lost while running it" if run.key == attempt.current else "not run"
            on_end(run, {"status": "failed", "reason": f"{where}, and no worker is left ({ended}); the next 'ekflow run' runs it"})
    while batcher.pending:
        run = batcher.pending.popleft()
        on_end(run, {"status": "failed", "reason": f"not run, and no worker is left ({ended}); the next 'ekflow run' runs it"})
