"""What a worker process does with the runs it is given: run them, log them, read them back.

:func:`execute_batch` is the function a Dask worker (or the serial mode) calls on a list of
tasks (:func:`make_task`: plain data). Each run's output goes to its log file; a run that raises
is reported failed with its traceback in its log, so one failure never stops the others; a
completed run is read back for its table readings. Taichi is imported only here (through
:mod:`tigrain.run`), so planning, resuming and the tables never pay for it.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import socket
import sys
import threading
import time as wallclock
import tomllib
import traceback
from pathlib import Path
from typing import Any

from ..errors import TigrainError
from ..scene import scene_from_dict, scene_to_toml
from .plan import Reader, RunSpec, recording_state

__all__ = ["WORKER_ENV", "SETUPS_FOLDER", "make_task", "execute_batch", "lost_attempts"]

#: Environment of the worker processes: one thread each (the processes are the parallelism).
#: ``TI_ENABLE_PYBUF=0``: Taichi would otherwise see the redirected ``sys.stdout`` of a run
#: (its progress goes to the run's log) as a notebook and wrap every kernel call.
WORKER_ENV = {"TIGRAIN_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "TI_ENABLE_PYBUF": "0"}

#: One run at a time per process: Taichi's runtime and the compiled engines are per process,
#: so a worker with several threads must not run two scenes at once.
_PROCESS_LOCK = threading.Lock()


class _LogStream:
    """A text stream appending to a run's log file (and optionally echoing elsewhere)."""

    def __init__(self, path: Path, echo=None):
        self.fh = open(path, "a", encoding="utf-8", buffering=1)
        self.echo = echo

    def write(self, text: str) -> int:
        self.fh.write(text)
        if self.echo is not None:
            self.echo.write(text)
        return len(text)

    def flush(self) -> None:
        self.fh.flush()
        if self.echo is not None:
            self.echo.flush()

    def isatty(self) -> bool:
        return False

    def close(self) -> None:
        self.fh.close()


#: How a log's line opening an attempt ends: the time it started, UTC.
_STAMP = "%Y-%m-%d %H:%M:%S.%f"
#: The lines that end an attempt: an attempt without one was lost with its worker.
_ENDINGS = ("completed after", "failed after", "the batch stopped")


def _start_line(what: str) -> str:
    """A log's line opening an attempt: what runs, where, and when (UTC)."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime(_STAMP)[:-5]
    return f"started {what} on {socket.gethostname()} (pid {os.getpid()}) at {now} UTC\n"


def _started_at(line: str) -> float | None:
    """The UTC time stamp of :func:`_start_line` as seconds since the epoch (None: none)."""
    _, sep, stamp = line.rstrip().rpartition(" at ")
    try:
        t = datetime.datetime.strptime(stamp.removesuffix(" UTC"), _STAMP)
    except ValueError:
        return None
    return t.replace(tzinfo=datetime.timezone.utc).timestamp() if sep else None


def lost_attempts(log: Path) -> tuple[int, float]:
    """The attempts of a run in this sweep that its log opens and never ends (their worker
    died: killed, preempted, out of memory), and the worker time they took, from each one's
    start to the next one's (the last: to the log's last write). A sweep removes its runs'
    old logs before it starts, so a log holds this sweep's attempts only."""
    try:
        text = log.read_text(encoding="utf-8", errors="replace")
        last_write = log.stat().st_mtime
    except OSError:
        return 0, 0.0
    attempts: list[list] = []  # [start time, ended]
    for line in text.splitlines():
        if line.startswith("started "):
            attempts.append([_started_at(line), False])
        elif attempts and line.startswith(_ENDINGS):
            attempts[-1][1] = True
    n, lost = 0, 0.0
    for k, (t0, ended) in enumerate(attempts):
        if ended:
            continue
        n += 1
        t1 = attempts[k + 1][0] if k + 1 < len(attempts) else last_write
        if t0 is not None and t1 is not None:
            lost += max(0.0, t1 - t0)
    return n, lost


#: The folder, in a sweep's output folder, of the set-ups its runs share (tigrain.protocol.setups).
SETUPS_FOLDER = "setups"


def make_task(spec: RunSpec, shared_setups: bool = True) -> dict[str, Any]:
    """What a worker needs of a run: plain data (the scene as its resolved TOML)."""
    setups = spec.path.parent.resolve() / SETUPS_FOLDER if shared_setups else None
    return {"run_id": spec.run_id, "scene_toml": scene_to_toml(spec.scene),
            "path": str(spec.path.resolve()), "log": str(spec.log.resolve()),
            "setups": None if setups is None else str(setups)}


def execute_batch(tasks: list[dict[str, Any]], reader: Reader | None = None,
                  in_process: bool = False, echo: bool = True) -> list[dict[str, Any]]:
    """Run the tasks (each a run of :func:`_task`) in this process; one outcome dict each.

    This is the function the workers call: it sets :data:`WORKER_ENV` where unset and sends
    each run's output (progress lines, Taichi's banners) to the run's log file.
    ``in_process`` (the serial mode) leaves the environment and stdout alone and, with
    ``echo``, copies the progress lines to stderr as well. A run that raises is caught and
    reported as ``{"status": "failed", "error": ...}`` with its traceback in the log, so one
    failure never stops the others. The outcome of a completed run carries its table readings
    (``reader.readings(path)``; no ``reader``: not read back).

    A task whose recording an earlier attempt already finished (its worker died after
    closing it, e.g. killed for memory in the rewrite at the end) is not run again: the
    ``reader`` finds it finished (:func:`~tigrain.sweep.plan.recording_state`) and its
    outcome is read from it.

    Batching: a batch holds runs sharing one compile key (:func:`tigrain.scene.compile_key`,
    :func:`batches`). Several fresh runs go as the scenes of one Simulation
    (:func:`tigrain.run.run_batch`); a run with a checkpoint to resume goes alone.
    """
    if not in_process:
        for k, v in WORKER_ENV.items():  # an existing cluster's workers may not have them
            os.environ.setdefault(k, v)
    readings = reader.readings if reader is not None else None
    with _PROCESS_LOCK:
        outcomes = {}
        for t in tasks:
            done = _finished_earlier(t, reader)
            if done is not None:
                outcomes[t["run_id"]] = done
        todo = [t for t in tasks if t["run_id"] not in outcomes]
        fresh = [t for t in todo if not _resumable_task(t)] if len(todo) > 1 else []
        outcomes.update({t["run_id"]: _execute_one(t, readings, in_process, echo)
                         for t in todo if t not in fresh or len(fresh) == 1})
        if len(fresh) > 1:
            outcomes.update(zip([t["run_id"] for t in fresh],
                                _execute_together(fresh, readings, in_process, echo)))
        return [outcomes[t["run_id"]] for t in tasks]


def _finished_earlier(task: dict[str, Any], reader: Reader | None) -> dict[str, Any] | None:
    """The outcome of a task whose recording an earlier attempt of this sweep finished
    (the sweep planned it unfinished, so no other could have); None: it is to run."""
    path, log = Path(task["path"]), Path(task["log"])
    if reader is None or not path.exists():
        return None
    try:
        scene = scene_from_dict(tomllib.loads(task["scene_toml"]))
    except (TigrainError, tomllib.TOMLDecodeError):
        return None
    state, values = recording_state(path, scene, reader)
    if state != "finished":
        return None
    n_lost, lost_s = lost_attempts(log)
    outcome = _outcome(task["run_id"], "completed", attempts=1 + n_lost, lost_s=lost_s)
    outcome["readings"] = values
    stream = _LogStream(log)
    stream.write(_start_line(task["run_id"]))
    stream.write(f"completed after 0.0 s: an earlier attempt had finished the recording "
                 f"(attempt {1 + n_lost}; {lost_s:.1f} s of worker time lost)\n")
    stream.close()
    return outcome


def _resumable_task(task: dict[str, Any]) -> bool:
    """Whether a task's run resumes from a checkpoint (then it runs alone); a scene that
    does not even load is left to :func:`_execute_one`, which reports it."""
    try:
        scene = scene_from_dict(tomllib.loads(task["scene_toml"]))
    except (TigrainError, tomllib.TOMLDecodeError):
        return True
    return _checkpoint_cycle(Path(task["path"]), scene) is not None


class _Tee:
    """A text stream writing to several (the logs of a batch's runs)."""

    def __init__(self, streams):
        self.streams = list(streams)

    def write(self, text: str) -> int:
        for st in self.streams:
            st.write(text)
        return len(text)

    def flush(self) -> None:
        for st in self.streams:
            st.flush()

    def isatty(self) -> bool:
        return False


def _execute_together(tasks: list[dict[str, Any]], readings, in_process: bool,
                      echo: bool) -> list[dict[str, Any]]:
    """Fresh runs of one compile key as one batch (``tigrain.run.run_batch``); each log
    gets the batch's lines. A run that fails stops the batch: it is reported failed and the
    others run again as a batch without it (their recordings restarted); an error that
    names no run has each run again alone."""
    t0 = wallclock.perf_counter()
    ids = [t["run_id"] for t in tasks]
    paths = [Path(t["path"]) for t in tasks]
    streams = [_LogStream(Path(t["log"])) for t in tasks]
    tee = _Tee(streams)
    if in_process and echo:
        tee.streams.append(sys.stderr)
    earlier = [lost_attempts(Path(t["log"])) for t in tasks]
    tee.write(_start_line(f"{', '.join(ids)} as one batch of {len(tasks)}"))
    failure: Exception | None = None
    try:
        scenes = [scene_from_dict(tomllib.loads(t["scene_toml"])) for t in tasks]
        for path in paths:
            path.unlink(missing_ok=True)  # an interrupted or stale recording: anew
        with contextlib.redirect_stderr(tee), (
                contextlib.nullcontext() if in_process else contextlib.redirect_stdout(tee)):
            from ..run import run_batch

            run_batch(scenes, paths, progress=True)
    except Exception as exc:  # noqa: BLE001 - reported below, run by run
        failure = exc
    wall = wallclock.perf_counter() - t0
    k = getattr(failure, "scene_index", None)  # a SimulationError names its scene
    if failure is not None and not (isinstance(k, int) and 0 <= k < len(tasks)):
        tee.write("".join(traceback.format_exception(failure)))
        tee.write(f"the batch stopped ({type(failure).__name__}: {failure}); each run "
                  "again alone\n")
        for st in streams:
            st.close()
        return [_execute_one(t, readings, in_process, echo) for t in tasks]
    if failure is not None:
        failed = _outcome(ids[k], "failed", wall, f"{type(failure).__name__}: {failure}")
        streams[k].write("".join(traceback.format_exception(failure)))
        streams[k].write(f"failed after {wall:.1f} s: {failed['error']}\n")
        for j, st in enumerate(streams):
            if j != k:
                st.write(f"the batch stopped at a failure of {ids[k]}; running again without "
                         "it\n")
            st.close()
        rest = [t for j, t in enumerate(tasks) if j != k]
        again = (_execute_together(rest, readings, in_process, echo) if len(rest) > 1
                 else [_execute_one(t, readings, in_process, echo) for t in rest])
        return again[:k] + [failed] + again[k:]
    outcomes = []
    for run_id, path, st, (n_lost, lost_s) in zip(ids, paths, streams, earlier):
        outcome = _read_back(_outcome(run_id, "completed", wall, attempts=1 + n_lost,
                                      lost_s=lost_s), path, readings)
        st.write(f"completed after {wall:.1f} s (the batch's wall time)"
                 + (f": {outcome['error']}" if outcome["error"] else "") + "\n")
        st.close()
        outcomes.append(outcome)
    return outcomes


def _outcome(run_id: str, status: str, wall_time_s: float | None = None,
             error: str | None = None, attempts: int = 1, lost_s: float = 0.0
             ) -> dict[str, Any]:
    """What a worker reports of one run (:func:`execute_batch`): besides its status, the
    attempts it took in this sweep (more than 1: workers died under it, :func:`lost_attempts`)
    and the worker time those lost attempts took. (Where it resumed from is in its log and,
    ``processes.from_cycle``, in its recording's provenance.)"""
    return {"run_id": run_id, "status": status, "error": error, "wall_time_s": wall_time_s,
            "readings": None, "attempts": attempts, "lost_s": lost_s}


def _read_back(outcome: dict[str, Any], path: Path, readings) -> dict[str, Any]:
    """A completed run's table readings from its recording (an error if it does not read)."""
    if readings is None:
        return outcome
    try:
        outcome["readings"] = readings(path)
    except Exception as exc:  # noqa: BLE001 - the run itself completed
        outcome["error"] = f"reading the recording back failed: {type(exc).__name__}: {exc}"
    return outcome


def _checkpoint_cycle(path: Path, scene) -> int | None:
    """The load cycle of the checkpoint of this very scene beside the interrupted recording
    at ``path`` (``tigrain.run.check_resume``), from which the run goes on; None: none."""
    from ..run import check_resume

    if not path.exists():
        return None
    try:
        saved, extra, _ = check_resume(path)
    except TigrainError:
        return None
    return int(extra["cycles_done"]) if scene_to_toml(saved) == scene_to_toml(scene) else None


def _execute_one(task: dict[str, Any], readings, in_process: bool,
                 echo: bool) -> dict[str, Any]:
    path, log = Path(task["path"]), Path(task["log"])
    t0 = wallclock.perf_counter()
    n_lost, lost_s = lost_attempts(log)
    stream = _LogStream(log, echo=sys.stderr if in_process and echo else None)
    stream.write(_start_line(task["run_id"]))
    outcome = _outcome(task["run_id"], "failed", attempts=1 + n_lost, lost_s=lost_s)
    if n_lost:
        stream.write(f"attempt {1 + n_lost}: {n_lost} earlier attempt"
                     f"{'s' if n_lost != 1 else ''} lost with {'their' if n_lost != 1 else 'its'}"
                     f" worker ({lost_s:.1f} s of worker time)\n")
    try:
        scene = scene_from_dict(tomllib.loads(task["scene_toml"]))
        # The run's progress lines (a plain stream: no bar) and Taichi's banners go to the log.
        with contextlib.redirect_stderr(stream), (
                contextlib.nullcontext() if in_process else contextlib.redirect_stdout(stream)):
            from ..run import resume_run, run_scene

            cycle = _checkpoint_cycle(path, scene)
            if cycle is not None:
                stream.write(f"resuming from its checkpoint (cycle {cycle})\n")
                resume_run(path, progress=True)
            else:
                path.unlink(missing_ok=True)  # an interrupted or stale recording: anew
                run_scene(scene, path, progress=True, setups=task.get("setups"))
        outcome["wall_time_s"] = wallclock.perf_counter() - t0
        outcome["status"] = "completed"
        _read_back(outcome, path, readings)
    except Exception as exc:  # noqa: BLE001 - reported, the sweep goes on
        outcome["wall_time_s"] = wallclock.perf_counter() - t0
        outcome["error"] = f"{type(exc).__name__}: {exc}"
        stream.write(traceback.format_exc())
    finally:
        stream.write(f"{outcome['status']} after {wallclock.perf_counter() - t0:.1f} s"
                     + (f": {outcome['error']}" if outcome["error"] else "") + "\n")
        stream.close()
    return outcome


