"""Termination signals close the open recordings cleanly, saying why the run stopped."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any, Protocol

__all__ = ["StopSignal", "install_stop_handlers"]


class Closable(Protocol):
    """What a stop handler closes (a :class:`tigrain.io.recorder.Recorder`)."""

    @property
    def closed(self) -> bool: ...

    def close(self, reason: str = "completed", ok: bool = True) -> None: ...


class StopSignal(SystemExit):
    """Raised by the stop handlers when a termination signal arrives; exit status 128 + signum."""

    def __init__(self, signum: int):
        self.signum = signum
        self.reason = f"terminated by {signal.Signals(signum).name}"
        super().__init__(128 + signum)


def install_stop_handlers(*recorders: Closable) -> Callable[[], None]:
    """Make termination signals close the ``recorders`` cleanly (a batch has several);
    return a function that restores the old handlers.

    * SIGTERM (and SIGHUP where it exists): the recording is closed with reason
      ``"terminated by SIGTERM"`` (``ok=False``), then :class:`StopSignal` (a ``SystemExit``
      with status 128 + signum) unwinds the program.
    * SIGINT keeps raising ``KeyboardInterrupt`` (the handler is (re)set to Python's default
      one), and the recorder's context manager closes with ``"interrupted (KeyboardInterrupt)"``.
    * SIGKILL cannot be caught: the periodic flushes keep the file readable up to the last one.

    Signals can be handled only in the main thread; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def on_terminate(signum: int, frame: Any) -> None:
        stop = StopSignal(signum)
        for recorder in recorders:
            if not recorder.closed:
                recorder.close(stop.reason, ok=False)
        raise stop

    previous: dict[int, Any] = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            previous[sig] = signal.signal(sig, on_terminate)
    previous[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)

    return restore
