"""Running a sweep's runs: on a Dask cluster (a local one by default, one single-threaded
worker process per core; or an existing one) or one after another in this process."""

from __future__ import annotations

import contextlib
import logging
import os
import time as wallclock
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .cluster import (ALLOWED_FAILURES, ClusterError, WorkerWatch, allowed_failures,
                      check_workers, connect, reason)
from .plan import Reader, RunSpec
from .progress import SweepProgress
from .table import result_row
from .worker import WORKER_ENV, execute_batch, lost_attempts, make_task

__all__ = ["default_workers", "batches", "dispatch"]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _row_of(spec: RunSpec, outcome: Mapping[str, Any]) -> dict[str, Any]:
    return result_row(spec, outcome["status"], outcome.get("readings"),
                      error=outcome.get("error"), wall_time_s=outcome.get("wall_time_s"),
                      attempts=outcome.get("attempts"), lost_time_s=outcome.get("lost_s"))


def batches(specs: Sequence[RunSpec], size: int = 1) -> list[list[RunSpec]]:
    """Runs grouped by compile key and number of load cycles, at most ``size`` a group:
    the scenes that one worker advances together in one engine (:func:`execute_batch`)."""
    from ..scene import compile_key

    groups: dict[tuple, list[RunSpec]] = {}
    for s in specs:
        groups.setdefault((compile_key(s.scene), s.scene.load.cycles), []).append(s)
    out = []
    for group in groups.values():
        out += [group[k:k + size] for k in range(0, len(group), size)]
    return out


def dispatch(todo: Sequence[RunSpec], *, reader: Reader | None = None,
             scheduler: str | None = None,
             workers: int | None = None, serial: bool = False, batch: int = 1,
             shared_setups: bool = True, progress: SweepProgress | None = None,
             on_row: Callable[[dict[str, Any]], None] | None = None,
             poll_s: float = 0.5, connect_timeout_s: float = 30.0,
             worker_wait_s: float = 60.0) -> dict[str, dict[str, Any]]:
    """Run ``todo``; return ``{run id: row}`` for every run that ended (completed or failed).

    ``reader`` reads each completed recording back for its row's readings (the row holds
    only the run's status without one).

    ``shared_setups``: a run alone (not in a batch) takes the set-up of its bed from
    ``DIR/setups`` when an earlier run of the same bed stored it, else makes and stores it
    (:mod:`tigrain.protocol.setups`; the same results to the bit, without depositing the bed
    again).

    ``batch``: up to that many runs of one compile key go to a worker together and run as
    the scenes of one engine (one process, one thread: on a CPU this buys no speed over
    as many worker processes, ``docs/performance.md``; it is for a GPU's thousands of
    threads); 1 (default): one run a task.

    * ``serial``: one after another in this process (debugging; progress echoes to stderr);
    * ``scheduler``: an existing Dask cluster at that address, reached within
      ``connect_timeout_s`` (its workers must see the output folder at the same path and
      run the same code, :func:`~tigrain.sweep.cluster.check_workers`; single-threaded
      workers use it best);
    * otherwise a local Dask cluster of ``workers`` (default: one per core, at most one per
      run) single-threaded worker processes with :data:`WORKER_ENV`.

    A worker that dies takes only the runs it held: Dask gives them to another worker
    (:mod:`tigrain.sweep.cluster`), where each resumes from its checkpoint; the row counts the
    attempts and the worker time lost. A cluster with no worker for ``worker_wait_s`` stops
    the sweep with a :class:`~tigrain.sweep.cluster.ClusterError`; the same call resumes it.

    ``on_row`` is called with each row as its run ends (e.g. to rewrite the tables). On
    KeyboardInterrupt the pending runs are cancelled and the interrupt goes on: their
    recordings are left unfinished and run again next time. The local cluster spawns its
    worker processes, which import the calling script again: a script that calls this
    needs the usual ``if __name__ == "__main__":`` guard (``tigrain`` itself has it).
    """
    progress = progress or SweepProgress(len(todo), enabled=False)
    rows: dict[str, dict[str, Any]] = {}

    def finish(spec: RunSpec, outcome: Mapping[str, Any]) -> None:
        row = _row_of(spec, outcome)
        rows[spec.run_id] = row
        progress.ended(spec.run_id, row)
        if on_row is not None:
            on_row(row)

    for spec in todo:  # a log left by an earlier attempt would read as started
        spec.path.parent.mkdir(parents=True, exist_ok=True)
        spec.log.unlink(missing_ok=True)
    if not todo:
        return rows
    if serial:
        for group in batches(todo, batch):
            for spec in group:
                progress.started(spec.run_id)
            outcomes = execute_batch([make_task(s, shared_setups) for s in group],
                                     reader, in_process=True,
                                     echo=progress.enabled)
            for spec, outcome in zip(group, outcomes):
                finish(spec, outcome)
        return rows

    import dask
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        client = connect(scheduler, connect_timeout_s)
    else:
        n = max(1, min(workers or default_workers(), len(batches(todo, batch))))
        with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   env=dict(WORKER_ENV), dashboard_address=None,
                                   silence_logs=logging.ERROR)
        try:
            client = Client(cluster)
        except BaseException:
            cluster.close()
            raise
    futures: dict = {}
    try:
        if scheduler:
            info = client.scheduler_info(n_workers=-1).get("workers", {})
            check_workers(client, list(info))
            threads = sorted({w.get("nthreads", 1) for w in info.values()})
            retries = allowed_failures(client)
            progress.line(f"[sweep] cluster at {scheduler}: {len(info)} workers "
                          f"({', '.join(map(str, threads)) or '?'} threads each) running this "
                          "tigrain; a run whose worker dies goes to another "
                          + (f"up to {retries} times" if retries is not None else
                             "(the scheduler's allowed-failures)"))
            if any(t > 1 for t in threads):
                progress.line("[sweep] note: workers with several threads run one tigrain run "
                              "at a time each (start them with --nthreads 1)")
        watch = WorkerWatch(client, progress.line, wait_s=worker_wait_s,
                            verify=bool(scheduler), on_lost=progress.worker_lost)
        for group in batches(todo, batch):
            key = f"tigrain-sweep-{group[0].run_id}-{os.getpid()}-{wallclock.time_ns()}"
            fut = client.submit(execute_batch, [make_task(s, shared_setups) for s in group],
                                reader, key=key, pure=False)
            futures[fut] = group
        _collect(futures, progress, finish, poll_s, watch)
    except BaseException as exc:
        if isinstance(exc, ClusterError):  # the client's own reconnect logs tracebacks
            for name in ("distributed", "distributed.client"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        raise
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
    return rows


def _first_line(fut) -> str:
    """The first line of the error of a future that ended without a result."""
    try:
        fut.result(timeout=1)
    except Exception as exc:  # noqa: BLE001 - the error is what is asked for
        return reason(exc)
    return "no error"


def _collect(futures: dict, progress: SweepProgress, finish, poll_s: float,
             watch: WorkerWatch) -> None:
    """Wait for the futures, reporting starts (a run's log appears), ends, and the workers
    lost and joined."""
    pending = dict(futures)
    started: set[str] = set()
    logs = {s.run_id: s.log for group in futures.values() for s in group}
    while pending:
        for fut in [f for f in pending if f.done()]:
            if fut.cancelled():  # not by this sweep: the scheduler went away
                watch.scheduler_lost(_first_line(fut))
            group = pending.pop(fut)
            try:
                outcomes = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: workers died under it
                outcomes = [dict(zip(("attempts", "lost_s"), lost_attempts(s.log)),
                                 status="failed", error=f"{type(exc).__name__}: {exc}")
                            for s in group]
            for spec, outcome in zip(group, outcomes):
                if spec.run_id not in started:
                    started.add(spec.run_id)
                    progress.started(spec.run_id)
                finish(spec, outcome)
        for group in pending.values():
            for s in group:
                if s.run_id not in started and s.log.exists():
                    started.add(s.run_id)
                    progress.started(s.run_id)
        progress.tick(logs)
        if pending:
            watch.poll()
            wallclock.sleep(poll_s)

