"""``tigrain bench``: engine speed in grain-steps per second, with the machine's noise.

Cases (``--case``, default all):

* ``settled-175``: the deposited 175-grain bed of ``assets/scenes/partial.toml`` under the
  sleeper at the static load F0 (full contact law, friction with history);
* ``loaded-175``: the same bed under ``F0 + dF sin(2 pi f t)`` with f = 30 Hz, dF = 1 kN;
* ``scale`` (records ``scale-N``): cost per step and memory against the grain count. The
  175-grain bed deposited under gravity (no sleeper) is tiled side by side ``N / 175``
  times (every other copy mirrored, so copies meet wall side to wall side and symmetry
  side to symmetry side) in a container as many times wider, and timed after a short
  warm-up; one scene, ``--grains`` sets the counts, ``--threads`` the threads it runs on
  (1: one core; the grain-parallel schedule, ``--set solver.schedule=grain``, spreads a
  scene over them).
* ``speed-error`` (record ``speed-error-defaults``): the shipped defaults' point of the
  speed-against-error study (``docs/performance.md``): ``--error-cycles`` load cycles of
  ``assets/scenes/quick.toml`` (40 grains, ``--set`` applies) from one deposited bed at the
  defaults and at the reference step (Verlet, 2.5e-7 s), each in its own one-thread
  process; speed of the defaults' run and its errors of settlement, ``B`` and permanent
  contacts against the reference (``apps/speed_error.py``).

Each case runs for one scene on one core and for two workers on two cores, both as two
worker processes (one thread each) and as two batched scenes in one engine (two threads);
``--workers`` and ``--mode`` choose others (``benchmarks/gpu.sh``: 1,024 batched scenes on
a GPU).
Every figure is the median of ``--repeats`` timed segments of ``--steps`` steps, with the
min and max beside it, and with the machine's state over them: the share of CPU time its
hypervisor gave other guests (``steal_percent``) and the load average at their start
(``load_average``). Each record names the code measured (``git_commit``,
``git_modified``). The settled bed is deposited once and cached as a checkpoint
(``$TIGRAIN_CACHE``, default ``~/.cache/tigrain``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tigrain.bench import CASES, SCALE_GRAINS, deposit_once, run_case
from tigrain.errors import TigrainError

HELP = "measure engine speed (grain-steps per second)"
ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "assets" / "scenes" / "quick.toml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list of records")
    p.add_argument("--case", action="append", choices=CASES, help="case(s) to run")
    p.add_argument("--steps", type=int, default=20000, help="steps per timed segment")
    p.add_argument("--repeats", type=int, default=5, help="timed segments per figure")
    p.add_argument("--dt", type=float, default=1.0e-6, help="time step, s")
    p.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "partial.toml"),
                   metavar="SCENE.toml",
                   help="the scene whose settled bed the settled-175, loaded-175 and scale "
                        "cases time (default assets/scenes/partial.toml)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="scene override (repeatable)")
    p.add_argument("--workers", type=int, action="append",
                   help="worker counts to measure (default 1 and 2)")
    p.add_argument("--grains", type=int, nargs="+", default=list(SCALE_GRAINS),
                   help="grain counts of the scale case (multiples of the bed's count)")
    p.add_argument("--mode", choices=("processes", "batched"), action="append",
                   help="for --workers above 1: worker processes, one scene each, or one "
                        "process of that many batched scenes (default both)")
    p.add_argument("--threads", type=int, default=1,
                   help="threads of the scale case's one process (default 1)")
    p.add_argument("--error-cycles", type=int, default=10,
                   help="load cycles of the speed-error case")


def _noise_text(rec: dict) -> str:
    steal, load = rec.get("steal_percent"), rec.get("load_average")
    parts = ([f"steal {steal:.1f} %"] if steal is not None else []) + (
        [f"load {load:.2f}"] if load is not None else [])
    return f" ({', '.join(parts)})" if parts else ""


def main(args: argparse.Namespace) -> int:
    from apps.cli import UserError

    if args.steps < 1 or args.repeats < 1 or args.threads < 1:
        raise UserError("--steps, --repeats and --threads must be >= 1")
    if args.error_cycles < 3:
        raise UserError("--error-cycles must be >= 3 (the log law's fit needs 3 cycles)")
    with _stdout_to_stderr():  # Taichi's banner: keep --json output clean
        import taichi  # noqa: F401
    cases = args.case or list(CASES)
    workers = args.workers or [1, 2]
    # make sure the settled bed exists before workers race to create it
    records = []
    for case in cases:
        if case == "speed-error":
            rec = measure_speed_error(args.overrides, args.error_cycles)
            records.append(rec)
            if not args.json:
                print(f"{rec['case']}: {rec['grain_steps_per_s'] / 1e6:.2f} M grain-steps/s "
                      f"at dt {rec['dt']:.3g} s ({rec['reference_wall_s'] / rec['wall_s']:.1f}x "
                      f"the reference's speed); errors over {rec['cycles']} cycles: settlement "
                      f"{rec['settlement_error']:.3f}, B {rec['B_error']:.3f}, permanent "
                      f"contacts {rec['permanent_error']:.3f}", flush=True)
            continue
        if case == "scale":
            for n in args.grains:
                rec = run_case(case, 1, "single", args, n_grains=n)
                records.append(rec)
                if not args.json:
                    print(f"{rec['case']:12s} {rec['grain_steps_per_s'] / 1e6:6.2f} M "
                          f"grain-steps/s (min {rec['grain_steps_per_s_min'] / 1e6:.2f}, max "
                          f"{rec['grain_steps_per_s_max'] / 1e6:.2f}); "
                          f"{1e3 / rec['steps_per_s']:.3f} ms a step, {rec['contacts']} "
                          f"contacts, rss {rec['peak_rss_mb']:.0f} MB", flush=True)
            continue
        for w in workers:
            modes = ["single"] if w == 1 else (args.mode or ["processes", "batched"])
            for mode in modes:
                deposit_once(args.scene, args.overrides)
                rec = run_case(case, w, mode, args)
                records.append(rec)
                if not args.json:
                    print(f"{rec['case']:12s} workers={w} {rec['mode']:9s} "
                          f"{rec['grain_steps_per_s'] / 1e6:6.2f} M grain-steps/s "
                          f"(min {rec['grain_steps_per_s_min'] / 1e6:.2f}, max "
                          f"{rec['grain_steps_per_s_max'] / 1e6:.2f}); "
                          f"{rec['steps_per_s']:,.0f} steps/s a scene, "
                          f"rss {rec['peak_rss_mb']:.0f} MB{_noise_text(rec)}", flush=True)
    from tigrain.io.provenance import source_commit

    commit, modified = source_commit()  # the code measured, with each record
    for rec in records:
        rec.update(git_commit=commit, git_modified=modified)
    if args.json:
        print(json.dumps(records, indent=1))
    return 0


def measure_speed_error(overrides: list[str], cycles: int) -> dict:
    """The defaults' speed and errors against the reference on ``quick.toml``."""
    from apps.speed_error import DEFAULTS, REFERENCE, errors, run_variant, settled_bed

    base = [*overrides, "record.openings=false"]
    with _stdout_to_stderr():
        bed = settled_bed(str(QUICK), base)
    runs = {}
    for name, extra in (REFERENCE, DEFAULTS):
        runs[name] = run_variant(str(QUICK), base, extra, cycles, bed)
        if "error" in runs[name]:
            raise TigrainError(f"bench speed-error: {name} failed: {runs[name]['error']}")
    ref, run = runs[REFERENCE[0]], runs[DEFAULTS[0]]
    return {
        "case": "speed-error-defaults", "scene": QUICK.name, "n_grains": run["n_grains"],
        "n_scenes": 1, "workers": 1, "mode": "single", "dt": run["dt"],
        "integrator": run["integrator"], "cycles": cycles,
        "steps_per_s": run["steps"] / run["wall_s"],
        "grain_steps_per_s": run["steps"] / run["wall_s"] * run["n_grains"],
        "peak_rss_mb": run["peak_rss_mb"], "wall_s": run["wall_s"],
        "reference": REFERENCE[0], "reference_dt": ref["dt"],
        "reference_wall_s": ref["wall_s"], **errors(run, ref),
    }


def _stdout_to_stderr():
    import contextlib

    return contextlib.redirect_stdout(sys.stderr)
