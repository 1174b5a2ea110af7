"""The sweep's table: one row per run, written as ``sweep.csv`` and ``sweep.parquet``.

A row holds the run's id, its swept values, its status and error, its recording's path,
the readings of the recording (:data:`SUMMARY_COLUMNS`, computed by the analysis
package's ``summarize_run`` through the sweep's :class:`~tigrain.sweep.plan.Reader`),
whether its set-up was damped, its wall time and the code that made it.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .plan import RunSpec

__all__ = ["SUMMARY_COLUMNS", "PROVENANCE_COLUMNS", "ROW_COLUMNS", "result_row",
           "skipped_rows", "write_tables", "format_rows", "short_error", "fmt_number"]

#: Summary keys copied into each row (``analysis.summary.summarize_run``), in order.
SUMMARY_COLUMNS = (
    "frequency_hz", "dF_N", "F0_N", "width_fraction", "grains_count", "cycles_planned",
    "n_cycles", "stop_reason",
    "B_m", "se_B_hac_m", "r2", "acc_harmonic_g", "acc_max_g", "acc_median_g",
    "contact_loss_percent",
    "lags", "alpha",
    "joint_F", "joint_df", "joint_critical", "joint_reject",
    "directional_F", "directional_df", "directional_critical", "directional_reject",
    "law_error", "granger_error",
)
#: The provenance keys (``tigrain.io.provenance``) copied into each row: the code that made it
#: (the last process's, for a resumed run) and how many times the run was resumed.
PROVENANCE_COLUMNS = ("git_commit", "git_modified", "resumes")
#: Columns of every row besides the swept values (which come after ``run_id``).
#: ``attempts``: the workers a run took in the sweep that ran it (more than 1: workers
#: died under it), ``lost_time_s``: the worker time of its lost attempts.
ROW_COLUMNS = ("run_id", "status", "error", "path", *SUMMARY_COLUMNS, "setup_damped",
               "wall_time_s", "attempts", "lost_time_s", *PROVENANCE_COLUMNS)


def result_row(spec: RunSpec, status: str, values: Mapping[str, Any] | None = None,
               error: str | None = None, wall_time_s: float | None = None,
               attempts: int | None = None, lost_time_s: float | None = None
               ) -> dict[str, Any]:
    """One table row: id, swept values, status, error, path, ``values`` (:func:`readings`).

    The wall time is the recording's own (``run_scene``'s total: set-up, compile and load),
    else ``wall_time_s`` (for a failed run, the worker's time until the failure).
    ``attempts`` and ``lost_time_s`` are the sweep's that ran it (None for a skipped run).
    """
    values = dict(values or {})
    error = error or values.pop("readings_error", None)
    row: dict[str, Any] = {"run_id": spec.run_id, **spec.params, "status": status,
                           "error": error, "path": str(spec.path)}
    row.update({k: values.get(k) for k in SUMMARY_COLUMNS})
    row["setup_damped"] = values.get("setup_damped")
    wall = values.get("wall_time_s")
    wall = wall_time_s if wall is None else wall
    row["wall_time_s"] = None if wall is None else float(wall)
    row["attempts"] = attempts
    row["lost_time_s"] = None if lost_time_s is None else round(float(lost_time_s), 1)
    row.update({k: values.get(k) for k in PROVENANCE_COLUMNS})
    return row


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    first = [k for k in keys if k not in ROW_COLUMNS]  # the swept values
    return ["run_id", *first, *[k for k in ROW_COLUMNS if k != "run_id"]]


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, (list, tuple)):
        return " ".join(map(str, v))
    return v


def write_tables(rows: Sequence[Mapping[str, Any]], out: str | os.PathLike[str]) -> list[Path]:
    """Write ``sweep.csv`` and ``sweep.parquet`` (one row per run) into ``out``; their paths."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    cols = _columns(rows)
    csv_path, pq_path = out / "sweep.csv", out / "sweep.parquet"
    tmp = csv_path.with_suffix(".csv.tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(cols)
        for r in rows:
            writer.writerow([_csv_value(r.get(k)) for k in cols])
    os.replace(tmp, csv_path)

    arrays = {}
    for k in cols:
        values = [r.get(k) for r in rows]
        try:
            arrays[k] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[k] = pa.array([None if v is None else str(v) for v in values], pa.string())
    tmp = pq_path.with_suffix(".parquet.tmp")
    pq.write_table(pa.table(arrays), tmp)
    os.replace(tmp, pq_path)
    return [csv_path, pq_path]


def short_error(error: str | None, limit: int = 160) -> str:
    """The first non-empty line of an error text, cut to ``limit`` characters."""
    line = next((ln.strip() for ln in (error or "").splitlines() if ln.strip()), "")
    return line if len(line) <= limit else line[: limit - 3] + "..."


def fmt_number(x: Any, spec: str, scale: float = 1.0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x * scale, spec)


def format_rows(rows: Sequence[Mapping[str, Any]]) -> str:
    """A short fixed-width table of the rows: status, B, acceleration, contact loss, Granger."""
    headers = ["run", "status", "N", "B (mm)", "se_hac (mm)", "acc harm. (g)", "loss (%)",
               "F joint", "crit", "rej", "F z->h", "crit", "rej", "wall (s)"]

    def flag(x):
        return "-" if x is None else ("yes" if x else "no")

    cells = [[str(r["run_id"]), str(r["status"]), fmt_number(r.get("n_cycles"), ".0f"),
              fmt_number(r.get("B_m"), ".4g", 1e3), fmt_number(r.get("se_B_hac_m"), ".2g", 1e3),
              fmt_number(r.get("acc_harmonic_g"), ".3g"), fmt_number(r.get("contact_loss_percent"), ".3g"),
              fmt_number(r.get("joint_F"), ".2f"), fmt_number(r.get("joint_critical"), ".2f"),
              flag(r.get("joint_reject")), fmt_number(r.get("directional_F"), ".2f"),
              fmt_number(r.get("directional_critical"), ".2f"), flag(r.get("directional_reject")),
              fmt_number(r.get("wall_time_s"), ".1f")] for r in rows]
    widths = [max([len(h)] + [len(c[k]) for c in cells]) for k, h in enumerate(headers)]

    def join(items):
        first = items[0].ljust(widths[0])
        return "  ".join([first] + [s.rjust(w) for s, w in zip(items[1:], widths[1:])])

    lines = [join(headers), "-" * len(join(headers))] + [join(c) for c in cells]
    return "\n".join(lines) + "\n"



def skipped_rows(specs: Iterable[RunSpec]) -> dict[str, dict[str, Any]]:
    """Rows of the runs :func:`plan` found finished (status ``skipped``), from their recordings."""
    return {s.run_id: result_row(s, "skipped", s.values) for s in specs if s.finished}
