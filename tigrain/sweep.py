"""Sweeps: many runs of one base scene, planned and checked up front, run in parallel, resumable.

A sweep file (TOML, ``docs/sweeps.md``) names a base scene and the values to vary::

    name = "quick"                        # optional; default: the file's stem
    scene = "../scenes/quick.toml"        # base scene, relative to the sweep file
    [set]                                 # optional: fixed overrides of every run
    "load.cycles" = 5
    [grid]                                # optional: key -> list; every combination runs
    "load.frequency" = [20.0, 40.0]
    "load.dF" = [100.0, 200.0]
    [[runs]]                              # optional: a list of override tables, each
    id = "partial"                        # crossed with the whole grid; ``id`` names it
    "sleeper.width_fraction" = 0.5

Keys are scene keys (``section.key``, or ``seed``) written quoted (``"load.dF"``) or as TOML
dotted keys (``load.dF``); nested tables (``[set.load]``) are the same thing.

The stages, each a function here:

* :func:`load_sweep` reads and checks the file (:class:`SweepError` for a mistake);
* :func:`expand` lays the grid and the list out as runs with stable, readable ids made from
  each run's own swept values (``f20_dF500``, ``partial_f20_dF500``): adding values to a grid
  never renames the runs already made;
* :func:`plan` builds and validates every run's scene (base scene < ``[set]`` < the
  ``[[runs]]`` entry < the grid point < the command line's ``--set`` < ``--cycles``) and
  reads what is already in the output folder, before anything runs;
* :func:`dispatch` runs the runs still to do on a Dask cluster (a local one by default, one
  single-threaded worker process per core) or one after another in this process, and
  :class:`SweepProgress` reports them;
* :func:`result_row`, :func:`write_tables` and :func:`format_rows` make the table: one row per
  run, with the readings of :func:`analysis.summary.summarize_run`.

A run is *finished* when its recording exists, closed normally (``Run.ok``) and holds the
scene the sweep asks for; anything else (missing, interrupted, failed, other values) is run
again from scratch. Taichi is imported only inside the worker function
(:func:`execute_batch`), so planning, resuming and the tables never pay for it.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import itertools
import logging
import math
import os
import socket
import sys
import threading
import time as wallclock
import tomllib
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .errors import SceneError, TigrainError
from .scene import SECTION_TYPES, Scene, load_scene, parse_override, scene_to_flat, scene_to_toml

__all__ = [
    "SweepError", "Sweep", "RunSpec", "load_sweep", "expand", "plan", "run_id",
    "check_recording", "readings", "result_row", "skipped_rows", "ROW_COLUMNS",
    "SUMMARY_COLUMNS", "write_tables", "format_rows", "execute_batch", "batches", "dispatch",
    "SweepProgress", "WORKER_ENV", "default_workers", "short_error",
]

#: Environment of the worker processes: one thread each (the processes are the parallelism).
#: ``TI_ENABLE_PYBUF=0``: Taichi would otherwise see the redirected ``sys.stdout`` of a run
#: (its progress goes to the run's log) as a notebook and wrap every kernel call.
WORKER_ENV = {"TIGRAIN_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "TI_ENABLE_PYBUF": "0"}

#: Top-level keys of a sweep file.
SWEEP_KEYS = ("name", "scene", "description", "set", "grid", "runs")

#: Short names of common keys in run ids; other keys use their last part (``mass``).
ID_NAMES = {
    "load.frequency": "f", "load.dF": "dF", "load.F0": "F0", "load.cycles": "N",
    "sleeper.width_fraction": "wf", "sleeper.mass": "ms", "grains.count": "n",
    "grains.r_min": "rmin", "grains.r_max": "rmax", "seed": "seed",
}

#: Scene keys that must agree across a sweep: a worker process initialises Taichi once.
PROCESS_KEYS = ("solver.arch", "solver.precision")


class SweepError(TigrainError):
    """A sweep file, its overrides or its output folder is wrong: says where and what."""


# ---------------------------------------------------------------------------------------------
# The sweep file
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: keys are flat scene keys (``"load.dF"``)."""

    path: Path
    name: str
    scene: Path
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    runs: list[tuple[str | None, dict[str, Any]]]  # (id or None, overrides)
    description: str = ""

    @property
    def swept_keys(self) -> list[str]:
        """Keys that take several values: those of the ``[[runs]]`` entries, then the grid's."""
        keys: dict[str, None] = {}
        for _, values in self.runs:
            keys.update(dict.fromkeys(values))
        keys.update(dict.fromkeys(self.grid))
        return list(keys)


def _flatten(table: Mapping[str, Any], where: str, prefix: str = "") -> dict[str, Any]:
    """``{"load": {"dF": 1}}`` and ``{"load.dF": 1}`` -> ``{"load.dF": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, where, prefix=name + "."))
        elif name in out:
            raise SweepError(f"{where}: key '{name}' is given twice")
        else:
            out[name] = value
    return out


def check_key(key: str, value: Any = None, *, allow_name: bool = False) -> None:
    """Raise :class:`SceneError` unless ``key`` names a scene key (``section.key`` or ``seed``)."""
    parts = key.split(".")
    if len(parts) == 1:
        allowed = ("name", "seed") if allow_name else ("seed",)
        if key not in allowed:
            raise SceneError(key, value, "unknown key; top-level keys are "
                             + " and ".join(allowed) + ", others are section.key (e.g. load.dF)")
        return
    section = SECTION_TYPES.get(parts[0])
    if section is None or len(parts) != 2:
        raise SceneError(key, value, "unknown key; sections: " + ", ".join(SECTION_TYPES))
    names = [f.name for f in fields(section)]
    if parts[1] not in names:
        raise SceneError(key, value, "unknown key; allowed: " + ", ".join(names))


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and check a sweep file; the scenes themselves are checked by :func:`plan`."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file '{path}' not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file '{path}' is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise SweepError(f"sweep file '{path}' is not a UTF-8 text file") from None
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        raise SweepError(f"{path}: unknown key '{unknown[0]}'; a sweep file has "
                         + ", ".join(SWEEP_KEYS)
                         + " (scene values go in [set], [grid] or [[runs]])")

    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\\0"):
        raise SweepError(f"{path}: name = {name!r}: must be a non-empty string without slashes")
    if "scene" not in data:
        raise SweepError(f"{path}: no base scene: add scene = \"path/to/scene.toml\" "
                         "(relative to the sweep file)")
    if not isinstance(data["scene"], str):
        raise SweepError(f"{path}: scene = {data['scene']!r}: must be a path (a string)")
    scene = (path.parent / data["scene"]).resolve()
    if not scene.is_file():
        raise SweepError(f"{path}: base scene '{data['scene']}' not found (looked for "
                         f"'{scene}'; the path is relative to the sweep file)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"{path}: description must be a string")

    fixed_raw = data.get("set", {})
    if not isinstance(fixed_raw, Mapping):
        raise SweepError(f"{path}: [set] must be a table of key = value")
    fixed = _flatten(fixed_raw, f"{path} [set]")
    for key, value in fixed.items():
        _checked(path, "[set]", key, value, allow_name=True)

    grid_raw = data.get("grid", {})
    if not isinstance(grid_raw, Mapping):
        raise SweepError(f"{path}: [grid] must be a table of key = [values]")
    grid = _flatten(grid_raw, f"{path} [grid]")
    for key, values in grid.items():
        _checked(path, "[grid]", key, values)
        if not isinstance(values, list) or not values:
            raise SweepError(f"{path} [grid]: '{key}' = {values!r}: must be a non-empty list "
                             "of values")
        if len({repr(v) for v in values}) != len(values):
            raise SweepError(f"{path} [grid]: '{key}' = {values!r} repeats a value")
        if key in fixed:
            raise SweepError(f"{path}: '{key}' is both fixed ([set]) and swept ([grid]); "
                             "keep one")

    runs_raw = data.get("runs", [])
    if not isinstance(runs_raw, list) or not all(isinstance(r, Mapping) for r in runs_raw):
        raise SweepError(f"{path}: runs must be a list of tables ([[runs]])")
    runs: list[tuple[str | None, dict[str, Any]]] = []
    for k, entry in enumerate(runs_raw, start=1):
        where = f"[[runs]] entry {k}"
        entry = dict(entry)
        ident = entry.pop("id", None)
        if ident is not None and (not isinstance(ident, str) or not _safe(ident)
                                  or ident != ident.strip()):
            raise SweepError(f"{path} {where}: id = {ident!r}: must be a non-empty string of "
                             "letters, digits, '.', '+' and '-'")
        values = _flatten(entry, f"{path} {where}")
        for key, value in values.items():
            _checked(path, where, key, value)
            if key in grid:
                raise SweepError(f"{path} {where}: '{key}' is also swept in [grid]; keep one")
        runs.append((ident, values))
    return Sweep(path=path, name=name, scene=scene, fixed=fixed, grid=grid, runs=runs,
                 description=description)


def _checked(path: Path, where: str, key: str, value: Any, allow_name: bool = False) -> None:
    try:
        check_key(key, value, allow_name=allow_name)
    except SceneError as exc:
        raise SweepError(f"{path} {where}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# Runs and their ids
# ---------------------------------------------------------------------------------------------

_ID_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.+-")


def _safe(text: str) -> bool:
    return bool(text) and set(text) <= _ID_CHARS


def _id_value(value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (int, float)):
        text = format(value, "g")
    elif isinstance(value, (list, tuple)):
        text = "-".join(_id_value(v) for v in value)
    else:
        text = str(value)
    return "".join(c if c in _ID_CHARS else "-" for c in text) or "-"


def run_id(values: Mapping[str, Any], ident: str | None = None) -> str:
    """The id of one run from its own swept values, in order: ``f20_dF500``.

    ``ident`` (a ``[[runs]]`` entry's ``id``) stands for that entry's values. Ids depend on
    the run alone, never on the other runs, so they stay the same when a sweep grows.
    """
    parts = [ident] if ident else []
    parts += [ID_NAMES.get(k, k.rsplit(".", 1)[-1]) + _id_value(v) for k, v in values.items()]
    return "_".join(parts) or "base"


def expand(sweep: Sweep) -> list[tuple[str, dict[str, Any]]]:
    """``(run id, swept values)`` of every run: each ``[[runs]]`` entry crossed with the grid.

    The order is the file's: entries in turn, the grid's first key varying slowest.
    Raises :class:`SweepError` when two runs get the same id.
    """
    entries = sweep.runs or [(None, {})]
    keys = list(sweep.grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*sweep.grid.values())]
    out: list[tuple[str, dict[str, Any]]] = []
    seen: dict[str, int] = {}
    for ident, values in entries:
        for point in points:
            own = dict(values) if ident is None else {}
            rid = run_id({**own, **point}, ident)
            if rid in seen:
                raise SweepError(f"{sweep.path}: two runs get the id '{rid}' (runs {seen[rid] + 1} "
                                 f"and {len(out) + 1}); give the [[runs]] entries distinct ids "
                                 "or values")
            seen[rid] = len(out)
            out.append((rid, {**values, **point}))
    return out


@dataclass(frozen=True)
class RunSpec:
    """One planned run: its id, swept values, the validated scene and where it goes.

    ``params`` holds the resolved value of every key the sweep varies (also of a key this
    run's ``[[runs]]`` entry leaves at the base scene's value).
    """

    run_id: str
    params: dict[str, Any]
    scene: Scene
    path: Path  # recording
    log: Path  # progress lines and, for a failed run, the traceback
    state: str = "new"  # "new", "finished", or why it runs again
    #: readings of a finished recording (:func:`readings`), None otherwise
    values: dict[str, Any] | None = dataclasses.field(default=None, compare=False, repr=False)

    @property
    def finished(self) -> bool:
        return self.state == "finished"


def plan(sweep: Sweep, out: str | os.PathLike[str], overrides: Sequence[str] = (),
         cycles: int | None = None, check_existing: bool = True) -> list[RunSpec]:
    """Every run of the sweep with its validated scene, before anything runs.

    ``overrides`` (``"key=value"``, the command line's ``--set``) and ``cycles`` apply to
    every run; they may not name a swept key. With ``check_existing``, each run's recording
    in ``out`` is read: :attr:`RunSpec.state` is ``"finished"`` when it can be skipped.
    Raises :class:`SweepError` naming the run and the key of the first invalid scene.
    """
    cli: dict[str, Any] = {}
    for text in overrides:
        try:
            key, value = parse_override(text)
            check_key(key, value, allow_name=True)
        except SceneError as exc:
            raise SweepError(f"--set {text}: {exc}") from None
        cli[key] = value
    if cycles is not None:
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 0:
            raise SweepError(f"--cycles {cycles}: must be a whole number >= 0")
        cli["load.cycles"] = cycles
    swept = sweep.swept_keys
    for key in cli:
        if key in swept:
            option = "--cycles" if key == "load.cycles" and cycles is not None else f"--set {key}"
            raise SweepError(f"{option}: '{key}' is swept by {sweep.path}; an override of every "
                             "run would make them the same")

    out = Path(out)
    try:  # the base scene alone first: its own mistakes are not a run's
        base = load_scene(sweep.scene)
    except SceneError as exc:
        raise SweepError(f"base scene {sweep.scene} of {sweep.path}: {exc}") from None
    base_name = str(cli.get("name", sweep.fixed.get("name", base.name)))
    specs: list[RunSpec] = []
    for rid, values in expand(sweep):
        changes = {**sweep.fixed, **values, **cli, "name": f"{base_name}_{rid}"}
        try:
            scene = load_scene(sweep.scene, changes)
        except SceneError as exc:
            raise SweepError(f"run '{rid}' of {sweep.path}: {exc}") from None
        flat = scene_to_flat(scene)  # every swept key's resolved value, even where not set
        specs.append(RunSpec(run_id=rid, params={k: flat.get(k) for k in swept}, scene=scene,
                             path=out / f"{rid}.rrd", log=out / f"{rid}.log"))
    for key in PROCESS_KEYS:
        seen = {scene_to_flat(s.scene)[key] for s in specs}
        if len(seen) > 1:
            raise SweepError(f"{sweep.path}: '{key}' takes the values {sorted(seen)}; a sweep "
                             "runs one setting (a worker process initialises Taichi once)")
    if check_existing:
        checked = []
        for s in specs:
            state, run = check_recording(s)
            checked.append(dataclasses.replace(
                s, state=state, values=readings(run) if run is not None else None))
        specs = checked
    return specs


def check_recording(spec: RunSpec):
    """``(state, run)``: ``"finished"`` and the loaded run when ``spec`` need not run again.

    Otherwise ``state`` says why it runs (``"new"``, ``"not finished before ..."`` for an
    interrupted, killed or failed run, ``"made with other values ..."``, ``"unreadable
    recording ..."``) and ``run`` is None.
    """
    if not spec.path.exists():
        return "new", None
    from analysis.io import Run, load_run

    try:  # the static part decides; only a finished run is read whole (for its readings)
        run = Run(spec.path, static_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rerun
        return f"unreadable recording ({type(exc).__name__}: {exc})", None
    if not run.ok:
        reason = run.stop_reason or "never closed (killed?)"
        return f"not finished before ({reason})", None
    asked = scene_to_flat(spec.scene)
    defaults = scene_to_flat(Scene())
    # A key the recording lacks was added to tigrain after it was made: at its default the
    # run is the same one (defaults keep the earlier behaviour), so only other values count.
    differ = [k for k in sorted(set(asked) | set(run.scene))
              if asked.get(k) != run.scene.get(k)
              and not (k not in run.scene and k in defaults and asked.get(k) == defaults[k])]
    if differ:
        k = differ[0]
        more = f" and {len(differ) - 1} more" if len(differ) > 1 else ""
        return (f"made with other values ({k}: {run.scene.get(k)!r} recorded, "
                f"{asked.get(k)!r} asked{more})"), None
    try:
        return "finished", load_run(spec.path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rerun
        return f"unreadable recording ({type(exc).__name__}: {exc})", None


# ---------------------------------------------------------------------------------------------
# Rows
# ---------------------------------------------------------------------------------------------

#: Summary keys copied into each row (``analysis.summary.summarize_run``), in order.
SUMMARY_COLUMNS = (
    "frequency_hz", "dF_N", "F0_N", "width_fraction", "grains_count", "cycles_planned",
    "n_cycles", "stop_reason",
    "B", "se_B_hac", "r2", "acc_harmonic_g", "acc_max_g", "acc_median_g",
    "contact_loss_percent",
    "lags", "alpha",
    "joint_F", "joint_df", "joint_critical", "joint_reject",
    "directional_F", "directional_df", "directional_critical", "directional_reject",
    "law_error", "granger_error",
)
#: The provenance keys (``tigrain.provenance``) copied into each row: the code that made it
#: (the last process's, for a resumed run) and how many times the run was resumed.
PROVENANCE_COLUMNS = ("git_commit", "git_modified", "resumes")
#: Columns of every row besides the swept values (which come after ``run_id``).
ROW_COLUMNS = ("run_id", "status", "error", "path", *SUMMARY_COLUMNS, "setup_damped",
               "wall_time_s", *PROVENANCE_COLUMNS)


def readings(run) -> dict[str, Any]:
    """The table readings of a recording read back: :data:`SUMMARY_COLUMNS`, ``wall_time_s``
    and the code that made it (:data:`PROVENANCE_COLUMNS`; None for recordings that do not
    say).

    A failure of the fits leaves None and says why in ``readings_error``.
    """
    out: dict[str, Any] = dict.fromkeys(SUMMARY_COLUMNS)
    out["readings_error"] = None
    from analysis.summary import summarize_run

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


def result_row(spec: RunSpec, status: str, values: Mapping[str, Any] | None = None,
               error: str | None = None, wall_time_s: float | None = None) -> dict[str, Any]:
    """One table row: id, swept values, status, error, path, ``values`` (:func:`readings`).

    The wall time is the recording's own (``run_scene``'s total: set-up, compile and load),
    else ``wall_time_s`` (for a failed run, the worker's time until the failure).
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


def _fmt(x: Any, spec: str, scale: float = 1.0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x * scale, spec)


def format_rows(rows: Sequence[Mapping[str, Any]]) -> str:
    """A short fixed-width table of the rows: status, B, acceleration, contact loss, Granger."""
    headers = ["run", "status", "N", "B (mm)", "se_hac", "acc harm. (g)", "loss (%)",
               "F joint", "crit", "rej", "F z->h", "crit", "rej", "wall (s)"]

    def flag(x):
        return "-" if x is None else ("yes" if x else "no")

    cells = [[str(r["run_id"]), str(r["status"]), _fmt(r.get("n_cycles"), ".0f"),
              _fmt(r.get("B"), ".4g", 1e3), _fmt(r.get("se_B_hac"), ".2g", 1e3),
              _fmt(r.get("acc_harmonic_g"), ".3g"), _fmt(r.get("contact_loss_percent"), ".3g"),
              _fmt(r.get("joint_F"), ".2f"), _fmt(r.get("joint_critical"), ".2f"),
              flag(r.get("joint_reject")), _fmt(r.get("directional_F"), ".2f"),
              _fmt(r.get("directional_critical"), ".2f"), flag(r.get("directional_reject")),
              _fmt(r.get("wall_time_s"), ".1f")] for r in rows]
    widths = [max([len(h)] + [len(c[k]) for c in cells]) for k, h in enumerate(headers)]

    def join(items):
        first = items[0].ljust(widths[0])
        return "  ".join([first] + [s.rjust(w) for s, w in zip(items[1:], widths[1:])])

    lines = [join(headers), "-" * len(join(headers))] + [join(c) for c in cells]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# The worker side
# ---------------------------------------------------------------------------------------------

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


#: The folder, in a sweep's output folder, of the set-ups its runs share (tigrain.setups).
SETUPS_FOLDER = "setups"


def _task(spec: RunSpec, shared_setups: bool = True) -> dict[str, Any]:
    """What a worker needs of a run: plain data (the scene as its resolved TOML)."""
    setups = spec.path.parent.resolve() / SETUPS_FOLDER if shared_setups else None
    return {"run_id": spec.run_id, "scene_toml": scene_to_toml(spec.scene),
            "path": str(spec.path.resolve()), "log": str(spec.log.resolve()),
            "setups": None if setups is None else str(setups)}


def execute_batch(tasks: list[dict[str, Any]], in_process: bool = False,
                  echo: bool = True) -> list[dict[str, Any]]:
    """Run the tasks (each a run of :func:`_task`) in this process; one outcome dict each.

    This is the function the workers call: it sets :data:`WORKER_ENV` where unset and sends
    each run's output (progress lines, Taichi's banners) to the run's log file.
    ``in_process`` (the serial mode) leaves the environment and stdout alone and, with
    ``echo``, copies the progress lines to stderr as well. A run that raises is caught and
    reported as ``{"status": "failed", "error": ...}`` with its traceback in the log, so one
    failure never stops the others. The outcome of a completed run carries its table readings.

    Batching: a batch holds runs sharing one compile key (:func:`tigrain.scene.compile_key`,
    :func:`batches`). Several fresh runs go as the scenes of one Simulation
    (:func:`tigrain.run.run_batch`); a run with a checkpoint to resume goes alone.
    """
    if not in_process:
        for k, v in WORKER_ENV.items():  # an existing cluster's workers may not have them
            os.environ.setdefault(k, v)
    with _PROCESS_LOCK:
        fresh = [t for t in tasks if not _resumable_task(t)] if len(tasks) > 1 else []
        outcomes = {t["run_id"]: _execute_one(t, in_process, echo)
                    for t in tasks if t not in fresh or len(fresh) == 1}
        if len(fresh) > 1:
            outcomes.update(zip([t["run_id"] for t in fresh],
                                _execute_together(fresh, in_process, echo)))
        return [outcomes[t["run_id"]] for t in tasks]


def _resumable_task(task: dict[str, Any]) -> bool:
    """Whether a task's run resumes from a checkpoint (then it runs alone); a scene that
    does not even load is left to :func:`_execute_one`, which reports it."""
    from .scene import scene_from_dict

    try:
        scene = scene_from_dict(tomllib.loads(task["scene_toml"]))
    except (TigrainError, tomllib.TOMLDecodeError):
        return True
    return _resumable(Path(task["path"]), scene)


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


def _execute_together(tasks: list[dict[str, Any]], in_process: bool,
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
    tee.write(f"started {', '.join(ids)} as one batch of {len(tasks)} on "
              f"{socket.gethostname()} (pid {os.getpid()})\n")
    failure: Exception | None = None
    try:
        from .scene import scene_from_dict

        scenes = [scene_from_dict(tomllib.loads(t["scene_toml"])) for t in tasks]
        for path in paths:
            path.unlink(missing_ok=True)  # an interrupted or stale recording: anew
        with contextlib.redirect_stderr(tee), (
                contextlib.nullcontext() if in_process else contextlib.redirect_stdout(tee)):
            from .run import run_batch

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
        return [_execute_one(t, in_process, echo) for t in tasks]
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
        again = (_execute_together(rest, in_process, echo) if len(rest) > 1
                 else [_execute_one(t, in_process, echo) for t in rest])
        return again[:k] + [failed] + again[k:]
    outcomes = []
    for run_id, path, st in zip(ids, paths, streams):
        outcome = _read_back(_outcome(run_id, "completed", wall), path)
        st.write(f"completed after {wall:.1f} s (the batch's wall time)"
                 + (f": {outcome['error']}" if outcome["error"] else "") + "\n")
        st.close()
        outcomes.append(outcome)
    return outcomes


def _outcome(run_id: str, status: str, wall_time_s: float | None = None,
             error: str | None = None) -> dict[str, Any]:
    """What a worker reports of one run (:func:`execute_batch`)."""
    return {"run_id": run_id, "status": status, "error": error, "wall_time_s": wall_time_s,
            "readings": None}


def _read_back(outcome: dict[str, Any], path: Path) -> dict[str, Any]:
    """A completed run's table readings from its recording (an error if it does not read)."""
    from analysis.io import load_run

    try:
        outcome["readings"] = readings(load_run(path))
    except Exception as exc:  # noqa: BLE001 - the run itself completed
        outcome["error"] = f"reading the recording back failed: {type(exc).__name__}: {exc}"
    return outcome


def _resumable(path: Path, scene) -> bool:
    """Whether the interrupted recording at ``path`` has a checkpoint of this very scene
    (``tigrain.run.check_resume``), so that the run goes on from it."""
    from .run import check_resume

    if not path.exists():
        return False
    try:
        saved, _, _ = check_resume(path)
    except TigrainError:
        return False
    return scene_to_toml(saved) == scene_to_toml(scene)


def _execute_one(task: dict[str, Any], in_process: bool, echo: bool) -> dict[str, Any]:
    path, log = Path(task["path"]), Path(task["log"])
    t0 = wallclock.perf_counter()
    stream = _LogStream(log, echo=sys.stderr if in_process and echo else None)
    stream.write(f"started {task['run_id']} on {socket.gethostname()} (pid {os.getpid()})\n")
    outcome = _outcome(task["run_id"], "failed")
    try:
        from .scene import scene_from_dict

        scene = scene_from_dict(tomllib.loads(task["scene_toml"]))
        # The run's progress lines (a plain stream: no bar) and Taichi's banners go to the log.
        with contextlib.redirect_stderr(stream), (
                contextlib.nullcontext() if in_process else contextlib.redirect_stdout(stream)):
            from .run import resume_run, run_scene

            if _resumable(path, scene):
                stream.write("resuming from its checkpoint\n")
                resume_run(path, progress=True)
            else:
                path.unlink(missing_ok=True)  # an interrupted or stale recording: anew
                run_scene(scene, path, progress=True, setups=task.get("setups"))
        outcome["wall_time_s"] = wallclock.perf_counter() - t0
        outcome["status"] = "completed"
        _read_back(outcome, path)
    except Exception as exc:  # noqa: BLE001 - reported, the sweep goes on
        outcome["wall_time_s"] = wallclock.perf_counter() - t0
        outcome["error"] = f"{type(exc).__name__}: {exc}"
        stream.write(traceback.format_exc())
    finally:
        stream.write(f"{outcome['status']} after {wallclock.perf_counter() - t0:.1f} s"
                     + (f": {outcome['error']}" if outcome["error"] else "") + "\n")
        stream.close()
    return outcome


# ---------------------------------------------------------------------------------------------
# Dispatch and progress
# ---------------------------------------------------------------------------------------------


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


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
            b = row.get("B")
            what = (f"B = {_fmt(b, '.4g', 1e3)} mm, acc harmonic "
                    f"{_fmt(row.get('acc_harmonic_g'), '.3g')} g"
                    if b is not None else "completed")
        wall = row.get("wall_time_s")
        self._postfix()
        self.line(f"[sweep] {'ended' if row['status'] != 'failed' else 'failed'}    {run_id} "
                  f"after {_fmt(wall, '.1f')} s: {what}  ({self._counts()})")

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


def _row_of(spec: RunSpec, outcome: Mapping[str, Any]) -> dict[str, Any]:
    return result_row(spec, outcome["status"], outcome.get("readings"),
                      error=outcome.get("error"), wall_time_s=outcome.get("wall_time_s"))


def batches(specs: Sequence[RunSpec], size: int = 1) -> list[list[RunSpec]]:
    """Runs grouped by compile key and number of load cycles, at most ``size`` a group:
    the scenes that one worker advances together in one engine (:func:`execute_batch`)."""
    from .scene import compile_key

    groups: dict[tuple, list[RunSpec]] = {}
    for s in specs:
        groups.setdefault((compile_key(s.scene), s.scene.load.cycles), []).append(s)
    out = []
    for group in groups.values():
        out += [group[k:k + size] for k in range(0, len(group), size)]
    return out


def dispatch(todo: Sequence[RunSpec], *, scheduler: str | None = None,
             workers: int | None = None, serial: bool = False, batch: int = 1,
             shared_setups: bool = True, progress: SweepProgress | None = None,
             on_row: Callable[[dict[str, Any]], None] | None = None,
             poll_s: float = 0.5) -> dict[str, dict[str, Any]]:
    """Run ``todo``; return ``{run id: row}`` for every run that ended (completed or failed).

    ``shared_setups``: a run alone (not in a batch) takes the set-up of its bed from
    ``DIR/setups`` when an earlier run of the same bed stored it, else makes and stores it
    (:mod:`tigrain.setups`; the same results to the bit, without depositing the bed
    again).

    ``batch``: up to that many runs of one compile key go to a worker together and run as
    the scenes of one engine (one process, one thread: on a CPU this buys no speed over
    as many worker processes, ``docs/performance.md``; it is for a GPU's thousands of
    threads); 1 (default): one run a task.

    * ``serial``: one after another in this process (debugging; progress echoes to stderr);
    * ``scheduler``: an existing Dask cluster at that address (its workers must see the
      output folder at the same path; single-threaded workers use it best);
    * otherwise a local Dask cluster of ``workers`` (default: one per core, at most one per
      run) single-threaded worker processes with :data:`WORKER_ENV`.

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
            outcomes = execute_batch([_task(s, shared_setups) for s in group], in_process=True,
                                     echo=progress.enabled)
            for spec, outcome in zip(group, outcomes):
                finish(spec, outcome)
        return rows

    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot connect to the Dask scheduler at '{scheduler}': "
                             f"{exc}") from None
    else:
        n = max(1, min(workers or default_workers(), len(batches(todo, batch))))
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
            info = client.scheduler_info().get("workers", {})
            threads = sorted({w.get("nthreads", 1) for w in info.values()})
            progress.line(f"[sweep] cluster at {scheduler}: {len(info)} workers "
                          f"({', '.join(map(str, threads)) or '?'} threads each)")
            if any(t > 1 for t in threads):
                progress.line("[sweep] note: workers with several threads run one tigrain run "
                              "at a time each (start them with --nthreads 1)")
        for group in batches(todo, batch):
            key = f"tigrain-sweep-{group[0].run_id}-{os.getpid()}-{wallclock.time_ns()}"
            fut = client.submit(execute_batch, [_task(s, shared_setups) for s in group], key=key,
                                pure=False)
            futures[fut] = group
        _collect(futures, progress, finish, poll_s)
    except BaseException:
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


def _collect(futures: dict, progress: SweepProgress, finish, poll_s: float) -> None:
    """Wait for the futures, reporting starts (a run's log appears) and ends."""
    pending = dict(futures)
    started: set[str] = set()
    logs = {s.run_id: s.log for group in futures.values() for s in group}
    while pending:
        for fut in [f for f in pending if f.done()]:
            group = pending.pop(fut)
            try:
                outcomes = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. the worker process died
                outcomes = [{"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                            for _ in group]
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
            wallclock.sleep(poll_s)


def skipped_rows(specs: Iterable[RunSpec]) -> dict[str, dict[str, Any]]:
    """Rows of the runs :func:`plan` found finished (status ``skipped``), from their recordings."""
    return {s.run_id: result_row(s, "skipped", s.values) for s in specs if s.finished}
