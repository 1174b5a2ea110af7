"""The paper's figure ``Acc`` from a folder of recordings, with the numbers docs/results.md
quotes: settlement after the last cycle, permanent contact loss and accelerations.

    tigrain sweep assets/sweeps/acc.toml -o runs/acc
    python -m benchmarks.figure_acc runs/acc -o docs/figures/acc.png

Its numbers: docs/results.md, 'Figure `Acc`: settlement and contacts over 25 cycles at
20, 30 and 40 Hz, dF = 1.5 kN' (the figure and its table).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from analysis import figures
from analysis.io import load_run


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", help="folder of .rrd recordings (one per frequency)")
    p.add_argument("-o", "--out", default="docs/figures/acc.png")
    p.add_argument("--cycles", type=float, default=25)
    args = p.parse_args(argv)
    runs = sorted((load_run(q) for q in sorted(Path(args.runs).glob("*.rrd"))),
                  key=lambda r: float(r.scene["load.frequency"]))
    if not runs:
        raise SystemExit(f"no recordings in {args.runs}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figures.save(figures.plot_response(runs, max_cycles=args.cycles), out)
    print(f"figure: {out}")
    print("| f Hz | dF kN | settlement after the last cycle mm | permanent contacts z(1) -> z(N) "
          "| permanent contact loss % | peak a g (median) | harmonic a g (median) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for run in runs:
        n, h = run.cycle_series("/cycles/settlement")
        _, z = run.cycle_series("/cycles/permanent_contacts")
        _, a = run.cycle_series("/cycles/peak_acceleration")
        _, ah = run.cycle_series("/cycles/acceleration_amplitude")
        loss = 100.0 * (z[0] - z[-1]) / z[0] if z[0] > 0 else float("nan")
        print(f"| {run.scene['load.frequency']:.0f} | {run.scene['load.dF'] / 1e3:.1f} "
              f"| {h[-1] * 1e3:.3f} (cycle {int(n[-1])}) | {z[0]:.1f} -> {z[-1]:.1f} "
              f"| {loss:.1f} | {np.median(a):.2f} | {np.median(ah):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
