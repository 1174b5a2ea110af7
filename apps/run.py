"""``tigrain run SCENE.toml``: simulate one scene and write its recording."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from apps.cli import UserError

HELP = "simulate one scene and write its recording"

EPILOG = """\
checkpoints and resume:
  During loading the state is saved beside the recording every record.checkpoint_cycles
  load cycles (default 10; 0 = never): OUT.rrd -> OUT.ckpt.npz, written atomically, with
  the recording flushed first. A run stopped after a checkpoint (Ctrl-C, SIGTERM, SIGKILL,
  a crash, a full disk) continues with
      tigrain run --resume OUT.rrd
  which takes the scene and the number of cycles from the checkpoint, cuts the recording
  back to its length at that checkpoint and appends the rest of the run to it: one
  recording, same recording id, the same data as an uninterrupted run. A completed run
  removes its checkpoint; a new run at OUT removes an old one.

stopping:
  Ctrl-C (SIGINT) and SIGTERM/SIGHUP close the recording with the reason
  ("interrupted (KeyboardInterrupt)", "terminated by SIGTERM"); exit status 130 and
  128 + signal. SIGKILL leaves everything up to the last flush (every 1-2 s and at each
  checkpoint) without a reason. An output path that cannot be written is an error before
  the simulation starts; a disk that fills up stops the run with an error, the recording
  cut back to its last complete flush and, when there is room, saying why.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = EPILOG
    p.add_argument("scene", nargs="?", help="scene file (TOML); see assets/scenes/")
    p.add_argument("-o", "--out", help="output recording (.rrd); default runs/<name>.rrd")
    p.add_argument("--resume", metavar="OUT.rrd",
                   help="continue the stopped run recorded in OUT.rrd from its last checkpoint "
                        "(OUT.ckpt.npz); takes no scene, -o, --set or --cycles")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set load.dF=1000 (repeatable)")
    p.add_argument("--cycles", type=int, help="number of load cycles (overrides load.cycles)")
    p.add_argument("--no-record", action="store_true", help="run without writing a recording")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.add_argument("--setups", metavar="DIR",
                   help="share the set-up (deposition, static load) with other runs of the "
                        "same bed through DIR: taken from there when stored, else made and "
                        "stored (runs that differ only in load.dF, load.frequency, "
                        "load.cycles or name share it)")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true", help="also stream to a new Rerun viewer")
    live.add_argument("--connect", metavar="URL",
                      help="also stream to a running viewer, e.g. "
                           "rerun+http://127.0.0.1:9876/proxy")


def main(args: argparse.Namespace) -> int:
    from tigrain.errors import TigrainError
    from tigrain.scene import load_scene  # (no Taichi: a bad input is refused before it starts)

    if args.resume is not None:
        given = [name for name, on in (("a scene file", args.scene is not None),
                                       ("-o/--out", args.out is not None),
                                       ("--set", bool(args.overrides)),
                                       ("--cycles", args.cycles is not None),
                                       ("--no-record", args.no_record),
                                       ("--setups", args.setups is not None)) if on]
        if given:
            raise UserError(f"--resume takes the scene, output and cycles from the checkpoint; "
                            f"drop {', '.join(given)}")
        from tigrain.run import resume_run

        try:
            result = resume_run(args.resume, progress=not args.no_progress, spawn=args.spawn,
                                connect=args.connect)
        except TigrainError as exc:
            raise UserError(str(exc)) from None
        print_summary(result)
        return 0
    if args.scene is None:
        raise UserError("give a scene file (e.g. assets/scenes/quick.toml), or --resume OUT.rrd")
    overrides = list(args.overrides)
    if args.cycles is not None:
        if args.cycles < 0:
            raise UserError(f"--cycles {args.cycles}: must be >= 0")
        overrides.append(f"load.cycles={args.cycles}")
    try:
        scene = load_scene(args.scene, overrides)
    except TigrainError as exc:
        raise UserError(str(exc)) from None
    out = None if args.no_record else Path(args.out or Path("runs") / f"{scene.name}.rrd")
    if out is not None and not out.parent.is_dir():
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write recording '{out}': cannot create folder "
                            f"'{out.parent}' ({exc.strerror or exc})") from None
    if out is not None:
        from tigrain.io.rrd import check_output_path

        try:
            check_output_path(out)
        except TigrainError as exc:
            raise UserError(str(exc)) from None
    if scene.load.cycles == 0:
        print("tigrain run: load.cycles = 0: the set-up only (deposition"
              + (", sleeper placement and static load" if scene.sleeper.enabled else "")
              + "), no load cycle", file=sys.stderr)
    from tigrain.run import run_scene

    try:
        result = run_scene(scene, out, progress=not args.no_progress, spawn=args.spawn,
                           connect=args.connect, setups=args.setups)
    except TigrainError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        _say_how_to_resume(out)
        raise
    print_summary(result)
    return 0


def _say_how_to_resume(out: Path | None) -> None:
    """After an interrupt: where the run stopped and the command that continues it."""
    if out is None:
        print("tigrain run: interrupted (nothing was recorded)", file=sys.stderr)
        return
    from tigrain.protocol.checkpoint import read_extra
    from tigrain.run import checkpoint_path

    ckpt = checkpoint_path(out)
    try:
        cycle = int(read_extra(ckpt)[0]["cycles_done"])
    except Exception:  # noqa: BLE001 - no checkpoint, or none that reads
        print(f"tigrain run: interrupted before the first checkpoint; '{out}' keeps what was "
              "written and says why it stopped; run the same command again to start over",
              file=sys.stderr)
        return
    print(f"tigrain run: interrupted; the last checkpoint holds cycle {cycle} ({ckpt}); "
          f"continue with: tigrain run --resume {out}", file=sys.stderr)


def print_summary(result) -> None:
    bed = result.bed
    dep = result.deposition
    w = result.wall_time
    print(f"scene            {result.scene.name} (seed {result.scene.seed}, "
          f"{result.scene.grains.count} grains)")
    if dep:
        print(f"deposition       {dep['time']:.4g} s simulated, {dep['steps']} steps")
    print(f"bed height       {bed['bed_height'] * 1e3:.2f} mm")
    print(f"solid fraction   {bed['solid_fraction']:.3f} (the bed's core, below its top "
          "layer of 2 r_max; the maps' cells reach into the free surface)")
    print(f"coordination     {bed['coordination']:.2f} (grain-grain contacts per grain; "
          f"{bed['contacts']} contacts, {bed['boundary_contacts']} with boundaries)")
    print(f"max overlap      {bed['max_overlap'] * 1e6:.3g} um "
          f"({bed['max_overlap'] / result.scene.grains.r_min * 100:.3g} % of r_min); "
          f"mean {bed['mean_overlap'] * 1e6:.3g} um")
    if result.cycles is not None and len(result.cycles):
        from analysis.settlement import fit_log_law

        h = result.cycle_settlement
        z = result.cycle_permanent
        print(f"cycles           {len(result.cycles)}")
        print(f"final settlement {h[-1] * 1e3:.4g} mm (cycle average)")
        if len(h) >= 3:
            try:
                fit = fit_log_law(result.cycles, h)
                print(f"log law          h = A + B ln N: B = {fit.B * 1e3:.4g} +- "
                      f"{fit.se_B_hac * 1e3:.2g} mm (HAC), A = {fit.A * 1e3:.4g} +- "
                      f"{fit.se_A_hac * 1e3:.2g} mm (HAC), r2 = {fit.r2:.3f}")
            except ValueError as exc:
                print(f"log law          not fitted: {exc}")
        import numpy as np

        print(f"acceleration     {np.median(result.cycle_acc_amplitude):.3g} g at the load "
              f"frequency (acc_harmonic_g: median over cycles); peak |a| median "
              f"{np.median(result.cycle_peak_acc):.3g} g, max {result.cycle_peak_acc.max():.3g} g")
        if z[0] > 0:
            loss = 100 * (z[0] - z[-1]) / z[0]
            print(f"contact loss     {loss:.3g} % of permanent contacts "
                  f"(cycle 1 -> {len(h)}{'; negative: a gain' if loss < 0 else ''}); "
                  f"{result.openings} openings")
    print(f"time taken       {w.get('total', math.nan):.1f} s (set-up {w.get('setup', 0):.1f} s,"
          f" loading {w.get('loading', 0):.1f} s)")
    if result.provenance:
        from tigrain.io.provenance import describe

        print(f"code             {describe(result.provenance)}")
    if result.out:
        print(f"recording        {result.out}")
