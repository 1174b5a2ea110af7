"""A recording read back for a sweep's table: its static facts and its row's readings.

``tigrain sweep`` hands these two functions to the sweep as its
:class:`tigrain.sweep.Reader` (:data:`READER`): :func:`static_facts` decides whether a
recording in the output folder is a finished run of the scene asked for, and
:func:`table_readings` gives a finished run's row (the summary of
:func:`analysis.summary.summarize_run`, whether its set-up was damped, its wall time and
the code that made it).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tigrain.sweep.plan import Reader
from tigrain.sweep.table import PROVENANCE_COLUMNS, SUMMARY_COLUMNS

from .io import Run, load_run
from .summary import summarize_run

__all__ = ["static_facts", "table_readings", "readings", "setup_damped", "READER"]


def static_facts(path: str | Path) -> dict[str, Any]:
    """``{"ok", "stop_reason", "scene"}`` of the recording at ``path``, from its static part
    (raises :class:`analysis.io.RecordingReadError` or ``OSError`` on a file it cannot read)."""
    run = Run(Path(path), static_only=True)
    return {"ok": run.ok, "stop_reason": run.stop_reason, "scene": dict(run.scene)}


def table_readings(path: str | Path) -> dict[str, Any]:
    """:func:`readings` of the recording at ``path`` (read whole)."""
    return readings(load_run(path))


def readings(run) -> dict[str, Any]:
    """The table readings of a recording read back: the summary keys of a sweep row
    (:data:`tigrain.sweep.table.SUMMARY_COLUMNS`), ``setup_damped``, ``wall_time_s`` and the
    code that made it (:data:`~tigrain.sweep.table.PROVENANCE_COLUMNS`; None for recordings
    that do not say).

    A failure of the fits leaves None and says why in ``readings_error``.
    """
    out: dict[str, Any] = dict.fromkeys(SUMMARY_COLUMNS)
    out["readings_error"] = None
    try:
        summary = summarize_run(run)
    except Exception as exc:  # noqa: BLE001 - a row is kept whatever the readings do
        out["readings_error"] = f"readings failed: {type(exc).__name__}: {exc}"
    else:
        out.update({k: summary.get(k) for k in SUMMARY_COLUMNS})
    out["setup_damped"] = setup_damped(run.properties)
    wall = run.properties.get("wall_time_s")
    out["wall_time_s"] = None if wall is None else float(wall)
    out.update({k: run.provenance.get(k) for k in PROVENANCE_COLUMNS})
    return out


def setup_damped(properties: Mapping[str, Any]) -> bool | None:
    """Whether ``protocol.settle_damping`` came on in a set-up phase of the run whose
    recording has these properties (None: a recording that does not say)."""
    phases = ("deposition", "static")
    if any(f"setup.{p}_damped_from_s" in properties for p in phases):
        return True
    if any(f"setup.{p}_time_s" in properties for p in phases):
        return False
    return None


#: The reader ``tigrain sweep`` gives its sweeps.
READER = Reader(static=static_facts, readings=table_readings)
