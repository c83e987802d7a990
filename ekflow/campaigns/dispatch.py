"""Sending a campaign's runs to dask and taking their ends back, one run at a time.

Each run is one task (:func:`ekflow.campaigns.task.execute_run`); the worker announces when
it begins executing one and when the run itself starts, after the imports
(:data:`~ekflow.campaigns.task.START_TOPIC`), which is how the driver knows which runs were
really executing, and since when:

- a run past ``run_timeout`` is failed, and its worker restarted (the only way to stop a
  compiled loop);
- a run that dask gives up on because its worker died (``KilledWorker``) is failed only if it
  had begun; one that was merely queued on that worker, or on the restarted one, goes back
  to the queue (at most :data:`MAX_REQUEUES` times), whatever ``retries`` says;
- when the client loses its scheduler (killed, or its machine gone), the campaign stops with a
  one-line :class:`~ekflow.campaigns.errors.ClusterError`: the finished runs are kept and
  the rest are not recorded, so the next ``ekflow run`` runs them;
- when a SLURM cluster has no worker left and none can come (every job ended:
  :class:`~ekflow.campaigns.slurm_jobs.JobWatch`), the runs still waiting end ``failed``, saying
  which jobs ended how; a run lost with its worker names the SLURM job and its state.

The runs are sent in the order given (the campaign puts the costliest first), each with a dask
priority that keeps that order in the scheduler's queue, and named for the dashboard by its
scene and swept values (:func:`task_name`).

The loop's cost per run is constant: each future puts itself on a queue when it is done
(``add_done_callback``), rather than the driver asking all pending futures again each time.
"""

from __future__ import annotations

import queue
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from ekflow.campaigns.errors import ClusterError
from ekflow.campaigns.expand import Run
from ekflow.campaigns.schema import Campaign
from ekflow.campaigns.slurm_jobs import JobWatch
from ekflow.campaigns.store import Layout
from ekflow.campaigns.task import START_TOPIC, execute_run

# A run that never started can lose its place this many times (workers dying around it).
MAX_REQUEUES = 3
# Characters of a task's name on the dashboard.
MAX_NAME = 80


@dataclass
class _Attempt:
    run: Run
    future: Any
    began: bool = False
    started: float | None = None
    worker: str = ""
    slurm_job: str = ""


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
) -> None:
    """Run ``todo`` on ``client``; call ``on_end(run, summary)`` once for each, as it ends.

    Parameters
    ----------
    client
        A connected ``distributed.Client``.
    campaign, layout
        The campaign (``retries``, ``run_timeout``) and its output folder.
    todo
        The runs to do.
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
    """
    ended: queue.SimpleQueue = queue.SimpleQueue()
    starts: queue.SimpleQueue = queue.SimpleQueue()
    jobs = JobWatch(client)
    # The handler runs on the client's event-loop thread: only hand the event over.
    client.subscribe_topic(START_TOPIC, starts.put)
    # The dask key is the run's content hash plus this invocation's token and the attempt: a
    # scheduler that still remembers a previous result (a shared one) must not hand it back
    # for a run that --force asked to compute again.
    invocation = uuid.uuid4().hex[:8]
    attempts: dict[str, _Attempt] = {}
    requeued: dict[str, int] = {}
    priority = {run.key: len(todo) - position for position, run in enumerate(todo)}

    def submit(run: Run) -> None:
        run_file = layout.run_file(run.key)
        # the attempt number first: the dashboard's name stops at a word that is not all letters
        key = f"{task_name(run)}-{requeued.get(run.key, 0)}-{run.key}-{invocation}"
        future = client.submit(
            task,
            run.scene,
            run.parameters,
            str(run_file.resolve()),
            layout.relative(run_file),
            command,
            **({} if output is None else {"output": output}),
            key=key,
            retries=campaign.retries,
            priority=priority[run.key],
            pure=False,
        )
        attempts[key] = _Attempt(run, future)
        future.add_done_callback(ended.put)

    try:
        for run in todo:
            submit(run)
        while attempts or jobs.lost:
            finished = _next_ended(ended, poll_interval)
            _take_starts(starts, attempts)  # after the wait: a run's start precedes its end
            for future in finished:
                attempt = attempts.pop(future.key, None)
                if attempt is None:  # cancelled after its timeout, already recorded
                    continue
                gone = _scheduler_lost(future)
                if gone is not None:
                    from ekflow.campaigns.clusters import quiet_shutdown

                    quiet_shutdown()  # dask logs its failed reconnection with a traceback
                    raise ClusterError(
                        f"cluster: the scheduler was lost ({gone}); the finished runs are kept, and the next "
                        f"'ekflow run' runs the {len(attempts) + 1} others"
                    )
                summary, lost = _summary(future)
                if lost and not attempt.began and requeued.get(attempt.run.key, 0) < MAX_REQUEUES:
                    requeued[attempt.run.key] = requeued.get(attempt.run.key, 0) + 1
                    submit(attempt.run)
                    continue
                if lost and jobs.names(attempt.slurm_job):  # recorded once SLURM says how the job ended
                    jobs.add_lost(attempt.run, summary, attempt.slurm_job)
                    continue
                on_end(attempt.run, summary)
            _time_out(client, campaign, attempts, on_end)
            jobs.report_lost(on_end)
            gone = jobs.ended() if attempts else None
            if gone is not None:
                _end_waiting(attempts, on_end, gone)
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
        attempt.began, attempt.worker = True, message.get("worker", "")
        attempt.slurm_job = message.get("slurm_job") or ""
        if message.get("phase") == "start":
            attempt.started = time.monotonic()


def _time_out(
    client: Any, campaign: Campaign, attempts: dict[str, _Attempt], on_end: Callable[[Run, dict[str, Any]], None]
) -> None:
    now = time.monotonic()
    expired = [key for key, attempt in attempts.items() if attempt.started is not None and now - attempt.started > campaign.run_timeout]
    for key in expired:
        attempt = attempts.pop(key)
        attempt.future.cancel()
        on_end(attempt.run, {"status": "failed", "reason": f"timeout after {campaign.run_timeout:g} s"})
        _restart(client, attempt.worker)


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


def _summary(future: Any) -> tuple[dict[str, Any], bool]:
    """The task's result, or a ``failed`` entry saying why there is none; and whether its worker died."""
    from distributed import KilledWorker

    from ekflow.scenes.scene import failure_reason

    try:
        return future.result(), False
    except KilledWorker as error:
        return {"status": "failed", "reason": f"worker lost while running it: {failure_reason(error)}"}, True
    except Exception as error:  # noqa: BLE001 - one run's error must not stop the others
        return {"status": "failed", "reason": failure_reason(error)}, False


def _restart(client: Any, worker: str) -> None:
    """Restart the worker of a timed-out run: the only way to stop its compiled loop."""
    if not worker:
        return
    try:
        client.restart_workers([worker], raise_for_error=False)
    except Exception:  # noqa: BLE001 - a worker that cannot restart is the scheduler's to drop
        pass


def _end_waiting(attempts: dict[str, _Attempt], on_end: Callable[[Run, dict[str, Any]], None], ended: str) -> None:
    """End every run still waiting: no worker is left to run it (``ended``: which jobs ended how)."""
    for key in list(attempts):
        attempt = attempts.pop(key)
        attempt.future.cancel()
        where = "its worker was lost while running it" if attempt.began else "not run"
        on_end(attempt.run, {"status": "failed", "reason": f"{where}, and no worker is left ({ended}); the next 'ekflow run' runs it"})
