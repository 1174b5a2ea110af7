"""How much of a run's settlement comes in bursts: the staircase under the log law.

    python -m benchmarks.settlement_bursts RUN.rrd ... [--rate 0.05] [--window 20]

Per recording, from its cycle-averaged settlement (``analysis.io.Run.cycle_settlement``):
the settlement after the last cycle, the largest rise over ``--window`` consecutive cycles,
and the cycles that settle by more than ``--rate`` mm each with the share of the final
settlement they carry. Its numbers: docs/results.md, "Table 1 at the paper's 1000 cycles".
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def bursts(h_mm: np.ndarray, rate_mm: float, window: int) -> dict:
    """The burst figures of one settlement series ``h_mm`` (mm, one value a cycle)."""
    h = np.asarray(h_mm, dtype=float)
    if h.size < 2:
        raise ValueError(f"a settlement series of {h.size} cycle(s) has no increments")
    step = np.diff(h)
    w = min(window, h.size - 1)
    rise = h[w:] - h[:-w]
    fast = step > rate_mm
    final = float(h[-1])
    return {
        "final_mm": final,
        "max_rise_mm": float(rise.max()),
        "window": w,
        "fast_cycles": int(fast.sum()),
        "fast_share": float(step[fast].sum() / final) if final > 0 else float("nan"),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="recordings (.rrd)")
    p.add_argument("--rate", type=float, default=0.05, help="a fast cycle settles more than this, mm")
    p.add_argument("--window", type=int, default=20, help="cycles over which the largest rise is read")
    args = p.parse_args(argv)
    from analysis.io import load_run

    print(f"fast cycle: > {args.rate} mm; largest rise over {args.window} cycles")
    print("| run | cycles | settlement mm | largest rise mm | fast cycles | share of the settlement |")
    print("|---|---|---|---|---|---|")
    for path in args.runs:
        run = load_run(path)
        n, h = run.cycle_settlement
        b = bursts(1e3 * np.asarray(h), args.rate, args.window)
        print(f"| {path.stem} | {len(n)} | {b['final_mm']:.2f} | {b['max_rise_mm']:.2f} | "
              f"{b['fast_cycles']} | {100 * b['fast_share']:.0f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
