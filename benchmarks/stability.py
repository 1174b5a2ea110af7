"""Time-step stability of a loaded bed: energy balance and overlaps against dt / critical.

``critical_time_step`` is the limit of one contact (the lightest grain on a wall); a grain
in a bed has several contacts and vibrates faster, so the bed's own limit is lower. This
study runs ``quick.toml`` (40 grains, deposited, loaded, 3 cycles, energy bookkeeping on)
at fractions of the critical step, for the calibrated contacts (``c_n = c_t = 1000``) and
for contacts as stiff as the grain material (``c_n = c_t = 1``), and reports the largest
balance error as a fraction of the energy put through (``tigrain.engine.energy``), the largest
overlap, and the wall time. ``solver.dt_safety`` (the fraction the scene loader allows)
is chosen from it: docs/model.md, "Time step".

    python -m benchmarks.stability [--fractions 0.45 0.3 0.225 0.15] [--stiffness 1000 1]
                                   [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from tigrain.engine.energy import balance_error, energy_through
from tigrain.errors import SimulationError
from tigrain.scene import critical_time_step, load_scene
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
QUICK = str(ROOT / "assets" / "scenes" / "quick.toml")
BASE = ("record.energy=true", "contact.friction=on", "load.cycles=3",
        "solver.dt_safety=0.99")  # the study itself goes past the default limit


def run_case(c: float, fraction: float, cycles: int = 3) -> dict:
    stiff = [f"contact.c_n={c!r}", f"contact.c_t={c!r}"]
    probe = load_scene(QUICK, [*BASE, *stiff, "solver.dt=1e-12"])
    dt = fraction * critical_time_step(probe)
    sc = load_scene(QUICK, [*BASE, *stiff, f"solver.dt={dt!r}"])
    row = {"c_n": c, "fraction": fraction, "dt": dt, "k_n": sc.k_n}
    log = SampleLog()
    t0 = time.perf_counter()
    try:
        sim = Simulation(sc, observer=log)
        sim.setup()
        sim.load_cycles(cycles)
    except SimulationError as exc:
        row.update(error=str(exc).split(";")[0], wall_s=time.perf_counter() - t0)
        return row
    ch = log.channels()
    err = balance_error(ch)
    through = energy_through(ch)
    row.update(
        wall_s=time.perf_counter() - t0,
        energy_through_J=through,
        balance_error_J=float(np.abs(err).max()),
        balance_error=float(np.abs(err).max() / through),
        contact_residual=float(ch["contact_residual"][-1] / through),
        max_overlap_of_r_min=float(ch["depth_max"].max() / sc.grains.r_min),
        settlement_mm=float(1e3 * (ch["sleeper_y"][0] - ch["sleeper_y"][-1])),
    )
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.45, 0.3, 0.25, 0.225, 0.15])
    ap.add_argument("--stiffness", type=float, nargs="+", default=[1000.0, 1.0],
                    help="values of c_n = c_t")
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)
    rows = []
    print("| c_n | dt / critical | dt (s) | max balance error / energy through | "
          "contact residual / energy through | energy through (J) | max overlap / r_min | "
          "wall (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for c in args.stiffness:
        for f in args.fractions:
            r = run_case(c, f, args.cycles)
            rows.append(r)
            if "error" in r:
                print(f"| {c:g} | {f:g} | {r['dt']:.3g} | stopped: {r['error']} | | | | "
                      f"{r['wall_s']:.0f} |", flush=True)
            else:
                print(f"| {c:g} | {f:g} | {r['dt']:.3g} | {r['balance_error']:.2%} | "
                      f"{r['contact_residual']:+.2%} | {r['energy_through_J']:.3g} | {r['max_overlap_of_r_min']:.3%} | "
                      f"{r['wall_s']:.0f} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
