"""The progress of a sweep: a bar on a terminal, plain lines elsewhere, a line per run event."""

from __future__ import annotations

import os
import sys
import time as wallclock
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .table import fmt_number, short_error

__all__ = ["SweepProgress"]


def _last_line(path: Path, limit: int = 4096) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - limit))
            lines = fh.read().decode("utf-8", "replace").strip().splitlines()
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


class SweepProgress:
    """Overall progress (a tqdm bar on a TTY, plain lines elsewhere) and a line per run event.

    Per-run lines go out as runs start and end; every ``every_s`` seconds a status line
    gives each running run's latest progress line (from its log). ``bar=False`` keeps to
    plain lines on a TTY too (the serial mode, where the run's own lines go to stderr).
    """

    def __init__(self, total: int, stream=None, every_s: float = 30.0, enabled: bool = True,
                 bar: bool = True):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = bar and bool(getattr(self.stream, "isatty", lambda: False)())
        self.total = total
        self.done = self.failed = 0
        self.running: dict[str, float] = {}
        self.workers_lost: list[str] = []  # the addresses of the workers that died
        self.every_s = every_s
        self.last_status = wallclock.monotonic()
        self.bar = None
        if enabled and self.tty and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", desc="sweep", file=self.stream,
                            dynamic_ncols=True)
            self._postfix()

    def _postfix(self) -> None:
        if self.bar is not None:
            self.bar.n = self.done + self.failed
            self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}, "
                                     f"running {len(self.running)}", refresh=False)
            self.bar.refresh()

    def _counts(self) -> str:
        return (f"{self.done + self.failed}/{self.total}: done {self.done}, failed "
                f"{self.failed}, running {len(self.running)}")

    def line(self, text: str) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def started(self, run_id: str) -> None:
        self.running[run_id] = wallclock.monotonic()
        self._postfix()
        self.line(f"[sweep] started  {run_id}  ({self._counts()})")

    def ended(self, run_id: str, row: Mapping[str, Any]) -> None:
        self.running.pop(run_id, None)
        if row["status"] == "failed":
            self.failed += 1
            what = f"FAILED: {short_error(row.get('error'))}"
        else:
            self.done += 1
            b = row.get("B_m")
            what = (f"B = {fmt_number(b, '.4g', 1e3)} +- "
                    f"{fmt_number(row.get('se_B_hac_m'), '.2g', 1e3)} mm (HAC), acc harmonic "
                    f"{fmt_number(row.get('acc_harmonic_g'), '.3g')} g"
                    if b is not None else "completed")
        wall = row.get("wall_time_s")
        self._postfix()
        self.line(f"[sweep] {'ended' if row['status'] != 'failed' else 'failed'}    {run_id} "
                  f"after {fmt_number(wall, '.1f')} s: {what}  ({self._counts()})")

    def worker_lost(self, address: str) -> None:
        self.workers_lost.append(address)

    def tick(self, logs: Mapping[str, Path]) -> None:
        """Every ``every_s``: one line per running run with its log's latest line."""
        now = wallclock.monotonic()
        if not self.running or now - self.last_status < self.every_s:
            return
        self.last_status = now
        for rid, t0 in self.running.items():
            last = _last_line(logs[rid]) if rid in logs else ""
            self.line(f"[sweep]   {rid}: {now - t0:.0f} s, {last}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

