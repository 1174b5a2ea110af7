"""``tigrain sweep SWEEP.toml``: run a grid of scenes in parallel, resumably, into one folder.

The sweep file names a base scene and the values to vary (``docs/sweeps.md``; presets in
``assets/sweeps/``). Every run's scene is built and validated before anything runs; runs
whose recordings in the output folder are finished (and hold the same scene) are skipped,
the others run on a local Dask cluster (one single-threaded worker process per core), on an
existing cluster (``--scheduler``) or one after another in this process (``--serial``).
Each run writes ``DIR/<run id>.rrd`` and ``DIR/<run id>.log``; ``DIR/sweep.csv`` and
``DIR/sweep.parquet`` hold one row per run (rewritten as runs end). Before it starts, the
sweep says how much disk its recordings are expected to take. The exit status is 1 when a
run failed (the others still complete), 2 for a mistake in the input, 3 when the cluster
could not run it (unreachable, workers with other code, every worker lost): the same
command resumes it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from apps.cli import UserError

HELP = "run a grid of scenes (batched, parallel, resumable)"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {value}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", help="sweep file (TOML); see assets/sweeps/ and docs/sweeps.md")
    p.add_argument("-o", "--out", metavar="DIR",
                   help="output folder of the recordings and tables (default runs/<sweep name>)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key of every run, e.g. --set protocol.max_time=3 "
                        "(repeatable; not a swept key)")
    p.add_argument("--cycles", type=int, metavar="N",
                   help="load cycles of every run (overrides load.cycles)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://scheduler-host:8786 (its "
                            "workers must see DIR at the same path)")
    where.add_argument("--workers", type=_positive_int, metavar="N",
                       help="worker processes of the local cluster (default: one per core)")
    where.add_argument("--serial", "--no-dask", dest="serial", action="store_true",
                       help="no Dask: run one after another in this process (debugging)")
    p.add_argument("--connect-timeout", type=_positive_float, default=30.0, metavar="S",
                   help="seconds to reach the --scheduler before giving up (default 30)")
    p.add_argument("--worker-wait", type=_positive_float, default=60.0, metavar="S",
                   help="seconds the sweep waits for a worker when the cluster has none left "
                        "before it stops (exit 3; default 60)")
    p.add_argument("--batch", type=_positive_int, default=1, metavar="N",
                   help="runs a worker advances together as the scenes of one engine (runs "
                        "of one compile key; default 1). On a CPU worker processes do as "
                        "well; on a GPU, hundreds")
    p.add_argument("--no-shared-setups", dest="shared_setups", action="store_false",
                   help="each run deposits and statically loads its own bed (by default the "
                        "runs of one bed share one set-up through DIR/setups: same results, "
                        "see docs/sweeps.md)")
    p.add_argument("--dry-run", action="store_true",
                   help="validate and list the runs (and which are finished), run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress output")


def _where(args, todo) -> str:
    from tigrain.sweep import batches, default_workers

    groups = batches(todo, args.batch)
    batched = (f" in {len(groups)} batch{'es' if len(groups) != 1 else ''} of up to "
               f"{args.batch}" if args.batch > 1 else "")
    if args.serial:
        return "one after another in this process" + batched
    if args.scheduler:
        return f"on the Dask cluster at {args.scheduler}" + batched
    n = max(1, min(args.workers or default_workers(), len(groups)))
    return f"on a local Dask cluster of {n} worker{'s' if n != 1 else ''}" + batched


def main(args: argparse.Namespace) -> int:
    from analysis.readings import READER
    from tigrain.sweep import (ClusterError, SweepProgress, dispatch, format_rows, load_sweep,
                               plan, short_error, skipped_rows, write_tables)

    if args.cycles is not None and args.cycles < 0:
        raise UserError(f"--cycles {args.cycles}: must be >= 0")
    sweep = load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path("runs") / sweep.name
    if out.exists() and not out.is_dir():
        raise UserError(f"output '{out}' exists and is not a folder")
    specs = plan(sweep, out, args.overrides, args.cycles, reader=READER)  # nothing ran yet

    todo = [s for s in specs if not s.finished]
    swept = " x ".join(f"{k} ({len(v)})" for k, v in sweep.grid.items())
    if sweep.runs:
        swept = f"{len(sweep.runs)} [[runs]] entries" + (f" x {swept}" if swept else "")
    print(f"sweep {sweep.name}: {len(specs)} runs of {sweep.scene.name}"
          + (f" over {swept}" if swept else "") + f", into {out}")
    print(f"  {len(specs) - len(todo)} finished (skipped), {len(todo)} to run"
          + (f" {_where(args, todo)}" if todo else ""))
    for s in todo:
        if s.state != "new":
            print(f"  {s.run_id}: runs again: {s.state}")
    if todo:
        _disk_line(todo, out)
    if args.dry_run:
        for s in specs:
            values = ", ".join(f"{k} = {v!r}" for k, v in s.params.items())
            print(f"  {s.run_id:<28} {'finished' if s.finished else s.state:<10} {values}")
        return 0
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the output folder '{out}': {exc}") from None

    rows = skipped_rows(specs)
    order = [s.run_id for s in specs]

    def table() -> list[dict]:
        return [rows[r] for r in order if r in rows]

    def on_row(row: dict) -> None:
        rows[row["run_id"]] = row
        write_tables(table(), out)

    if rows:
        write_tables(table(), out)
    progress = SweepProgress(len(todo), enabled=not args.no_progress, bar=not args.serial)
    try:
        dispatch(todo, reader=READER, scheduler=args.scheduler, workers=args.workers,
                 serial=args.serial,
                 batch=args.batch, shared_setups=args.shared_setups, progress=progress,
                 on_row=on_row, connect_timeout_s=args.connect_timeout,
                 worker_wait_s=args.worker_wait)
    except ClusterError as exc:
        progress.close()
        left = [r for r in order if r not in rows]
        print(f"tigrain sweep: {exc}\n{len(left)} of {len(order)} runs not ended; the same "
              "command resumes them", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        progress.close()
        left = [r for r in order if r not in rows]
        print(f"tigrain sweep: interrupted with {len(left)} of {len(order)} runs not ended; "
              "the same command resumes", file=sys.stderr)
        raise
    finally:
        progress.close()

    final = table()
    written = write_tables(final, out)
    print()
    print(format_rows(final), end="")
    _print_table1(sweep, final)
    _print_losses(progress.workers_lost, final)
    n_ok = sum(r["status"] != "failed" for r in final)
    print(f"\nwritten to {out}: {', '.join(p.name for p in written)}, {n_ok} finished "
          f"recording{'s' if n_ok != 1 else ''} (<run id>.rrd) and their logs")
    failed = [r for r in final if r["status"] == "failed"]
    if failed:
        print(f"tigrain sweep: {len(failed)} of {len(final)} runs failed:", file=sys.stderr)
        for r in failed:
            print(f"  {r['run_id']}: {short_error(r['error'])} "
                  f"(log: {Path(r['path']).with_suffix('.log')})", file=sys.stderr)
        return 1
    return 0


def _disk_line(todo, out: Path) -> None:
    """The disk the runs' recordings are expected to take, beside what the folder has free."""
    import shutil

    from tigrain.io.size import expected_bytes

    need = sum(expected_bytes(s.scene) for s in todo)
    where = next((p for p in (out, *out.resolve().parents) if p.exists()), Path("."))
    free = shutil.disk_usage(where).free
    print(f"  recordings: about {_gb(need)} expected (docs/recording.md), {_gb(free)} free "
          f"on {where}")
    if need > free:
        print(f"tigrain sweep: warning: the recordings are expected to need {_gb(need)} and "
              f"{where} has {_gb(free)} free; a run that meets a full disk stops with its "
              "recording readable up to its last flush", file=sys.stderr)


def _gb(n: float) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB"


def _print_losses(workers_lost: list[str], rows: list[dict]) -> None:
    """What lost workers cost the sweep: the runs they held, redone, and the worker time."""
    redone = [r for r in rows if (r.get("attempts") or 1) > 1]
    if not workers_lost and not redone:
        return
    lost_s = sum(r.get("lost_time_s") or 0.0 for r in redone)
    print(f"\nworkers lost: {len(workers_lost)}; runs they held, redone: {len(redone)}"
          + (f" ({', '.join(r['run_id'] for r in redone)})" if redone else "")
          + f"; worker time lost: {lost_s:.1f} s")


def _print_table1(sweep, rows: list[dict]) -> None:
    """The paper's Table 1 layout, for sweeps over frequency and force amplitude only."""
    from analysis.table import PAPER_TABLE_1, format_table

    if not sweep.swept_keys or not set(sweep.swept_keys) <= {"load.frequency", "load.dF"}:
        return
    done = [r for r in rows if r["status"] != "failed"]
    paper = [r for r in done if r["frequency_hz"] is not None and r["dF_N"] is not None
             and any(abs(f - r["frequency_hz"]) < 1e-6 and abs(d - r["dF_N"] * 1e-3) < 1e-6
                     for f, d in PAPER_TABLE_1)]
    if len(done) < 2 or not paper:
        return

    print("\nTable 1 layout (paper: chi2 = its joint measure, l = N/100, N = 1000):")
    print(format_table(done), end="")
