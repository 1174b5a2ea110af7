"""An exclusive file lock between processes (Taichi-free: the tests' helpers use it too)."""

from __future__ import annotations

import contextlib
from pathlib import Path


@contextlib.contextmanager
def locked(path: Path):
    """An exclusive lock on ``path`` (fcntl where there is one; nothing elsewhere): the
    callers make a file that another process may be making at the same time, and without
    the lock they would make it twice, not wrongly."""
    try:
        import fcntl
    except ImportError:  # not POSIX: a second process may make the same file again
        yield
        return
    with open(path, "a+b") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:  # a file system without locks (some network mounts): go on unlocked
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
