"""An existing Dask cluster: reaching it, checking that its workers run this very code, and
watching them come and go while a sweep runs.

A sweep's results must not depend on where a run ran, so every worker must import the same
tigrain (and analysis) sources and the same Taichi and Rerun SDK as the process that plans
the sweep: :func:`code_identity` is that fingerprint, :func:`check_workers` compares it on
every worker (the ones there at the start and every one that joins later) and names a
worker that differs or cannot import tigrain at all, instead of the pickle traceback a task
would end in.

Lost workers are Dask's to handle: the scheduler gives a task whose worker died to another
worker, up to ``distributed.scheduler.allowed-failures`` times (Dask's default 3; the local
cluster sets :data:`ALLOWED_FAILURES`), and a run given again resumes from its checkpoint
(``tigrain.sweep.worker``). A run that raises is not retried: the scene, not the worker,
failed, and would fail again. :class:`WorkerWatch` reports each worker lost or joined, and
stops the sweep when it has had no worker for ``wait_s``; rerunning the same command resumes.
"""

from __future__ import annotations

import functools
import hashlib
import sys
import time as wallclock
from pathlib import Path

from ..errors import TigrainError
from .table import short_error

__all__ = ["ClusterError", "ALLOWED_FAILURES", "connect", "code_identity", "check_workers",
           "allowed_failures", "reason", "WorkerWatch"]


class ClusterError(TigrainError):
    """The Dask cluster cannot run the sweep: unreachable, workers with other code, or no
    worker left. Nothing is wrong with the sweep: fix the cluster and run it again."""


#: How many workers may die under one task before Dask reports it failed (``KilledWorker``):
#: the local cluster's setting, Dask's own default. Each death costs the run at most the
#: cycles since its last checkpoint.
ALLOWED_FAILURES = 3


def reason(exc: BaseException) -> str:
    """An error in one line: its text's first non-empty line, else its type's name."""
    return short_error(str(exc)) or type(exc).__name__


def connect(address: str, timeout_s: float = 30.0):
    """A client of the Dask scheduler at ``address``; a one-line :class:`ClusterError` naming
    the address when it cannot be reached within ``timeout_s``."""
    from distributed import Client

    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at '{address}' within "
                           f"{timeout_s:g} s: {reason(exc)}") from None


def _source_digest(*packages: str) -> str:
    """sha256 over the Python sources of the packages (relative path and bytes of each)."""
    h = hashlib.sha256()
    for name in packages:
        module = sys.modules.get(name) or __import__(name)
        root = Path(module.__file__).parent
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_identity() -> dict[str, str]:
    """What a run's bits depend on in this process: the tigrain and analysis sources (a
    digest, so an uncommitted edit counts), the Taichi and Rerun SDK versions, and Python's."""
    from .. import __version__
    from ..io.provenance import _version

    return {"tigrain": __version__, "sources": _source_digest("tigrain", "analysis"),
            "taichi": _version("taichi"), "rerun-sdk": _version("rerun-sdk"),
            "python": f"{sys.version_info.major}.{sys.version_info.minor}"}


def _describe(identity: dict[str, str]) -> str:
    return ", ".join(f"{k} {v}" for k, v in identity.items())


def check_workers(client, addresses: list[str] | None = None) -> dict[str, dict[str, str]]:
    """Each worker's :func:`code_identity` (``addresses``: those workers; None: all); raises
    a :class:`ClusterError` naming every worker that differs from this process or cannot
    import tigrain."""
    here = code_identity()
    if addresses is not None and not addresses:
        return {}
    found = client.run(code_identity, workers=addresses, on_error="return")
    bad = []
    for worker, identity in sorted(found.items()):
        if isinstance(identity, BaseException):
            bad.append(f"  {worker}: cannot run tigrain ({reason(identity)}); install this tigrain "
                       "there (pip install -e . in the same checkout)")
        elif identity != here:
            diff = {k: v for k, v in identity.items() if here.get(k) != v}
            bad.append(f"  {worker}: {_describe(diff)} (here: "
                       f"{_describe({k: here.get(k, '?') for k in diff})})")
    if bad:
        raise ClusterError(f"{len(bad)} worker{'s' if len(bad) != 1 else ''} of the cluster "
                         "run other code than this process (a run's results would depend "
                         "on where it ran):\n" + "\n".join(bad))
    return found


def allowed_failures(client) -> int | None:
    """The scheduler's ``allowed-failures`` (None where it does not say)."""
    try:
        return int(client.run_on_scheduler(
            lambda dask_scheduler: dask_scheduler.allowed_failures))
    except Exception:  # noqa: BLE001 - a scheduler that does not run client code
        return None


class WorkerWatch:
    """The workers of a running sweep's cluster, polled every ``every_s``: a line for each
    worker lost or joined (joiners are checked with :func:`check_workers`), and a
    :class:`ClusterError` once the cluster has had no worker for ``wait_s``."""

    def __init__(self, client, say, wait_s: float = 60.0, every_s: float = 2.0,
                 verify: bool = True, on_lost=None):
        self.client, self.say, self.wait_s, self.every_s = client, say, wait_s, every_s
        self.on_lost = on_lost
        if wait_s <= 0:
            raise ValueError(f"wait_s must be > 0, got {wait_s}")
        self.verify = verify
        self.workers = set(self._addresses())
        self.last_poll = wallclock.monotonic()
        self.empty_since: float | None = None if self.workers else self.last_poll

    def _addresses(self) -> list[str]:
        if self.client.status != "running":  # the connection to the scheduler is lost
            self.scheduler_lost(f"the client is {self.client.status}")
        try:
            return list(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        except Exception as exc:  # noqa: BLE001 - the scheduler is gone or out of reach
            self.scheduler_lost(reason(exc))

    @staticmethod
    def scheduler_lost(reason: str):
        """Stop the sweep: the connection to the scheduler is gone, and with it the runs
        it held (Dask cancels them)."""
        raise ClusterError(f"lost the Dask scheduler ({reason}); the runs not ended are left "
                           "to resume: run the same command again once it is back")

    def poll(self, force: bool = False) -> None:
        now = wallclock.monotonic()
        if not force and now - self.last_poll < self.every_s:
            return
        self.last_poll = now
        current = set(self._addresses())
        gone, new = sorted(self.workers - current), sorted(current - self.workers)
        for w in gone:
            if self.on_lost is not None:
                self.on_lost(w)
            self.say(f"[sweep] lost worker {w}: Dask gives its runs to the others (each "
                     "resumes from its checkpoint)")
        if new and self.verify:
            check_workers(self.client, new)
        for w in new:
            self.say(f"[sweep] worker {w} joined")
        self.workers = current
        if current:
            self.empty_since = None
            return
        if self.empty_since is None:
            self.empty_since = now
            self.say(f"[sweep] no worker left; waiting up to {self.wait_s:g} s for one")
        elif now - self.empty_since >= self.wait_s:
            raise ClusterError(f"all workers of the cluster were lost and none joined within "
                             f"{self.wait_s:g} s; the runs not ended are left to resume: "
                             "start workers and run the same command again")
