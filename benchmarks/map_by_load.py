"""The acceleration map read by load: B against the acceleration at each load amplitude.

    python -m benchmarks.map_by_load SUMMARY.csv [--plot FIG.png]

SUMMARY.csv is ``tigrain analyze``'s table of the map's runs (``tigrain analyze DIR ... -o
OUT`` writes ``OUT/summary.csv``). Per confinement, the median over the beds of each
(dF, f) cell's ``B`` (its column ``B_m``, m) and acceleration (``acc_harmonic_g``), and a
figure of ``B`` against the acceleration with the runs of one amplitude joined: whether
``B`` follows the acceleration alone, as the paper reads it, or the amplitude too. Its
numbers: docs/results.md, "B against acceleration".
"""

from __future__ import annotations

import argparse
import csv
import statistics
from collections import defaultdict
from pathlib import Path


def cells(rows: list[dict]) -> dict:
    """``{(width fraction, dF N, f Hz): [(B mm, acceleration g), ...]}`` of the fitted runs."""
    out: dict = defaultdict(list)
    for r in rows:
        if r.get("B_m") and r.get("acc_harmonic_g"):
            key = (float(r["width_fraction"]), float(r["dF_N"]), float(r["frequency_hz"]))
            out[key].append((1e3 * float(r["B_m"]), float(r["acc_harmonic_g"])))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("summary", type=Path, help="tigrain analyze's summary.csv of the map")
    p.add_argument("--plot", type=Path, help="also draw B against acceleration by amplitude")
    args = p.parse_args(argv)
    with open(args.summary, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if "B_m" not in (reader.fieldnames or []):
            p.error(f"{args.summary} has no column B_m (m): a summary.csv of an older "
                    "tigrain analyze? Run tigrain analyze on the runs again")
        grid = cells(list(reader))
    widths = sorted({k[0] for k in grid})
    amplitudes = sorted({k[1] for k in grid})
    frequencies = sorted({k[2] for k in grid})
    for w in widths:
        name = "partially" if w < 1 else "fully"
        print(f"\n{name} confined (width fraction {w:g}): median B (mm) at the median "
              "acceleration (g) over the beds")
        print("| dF (kN) | " + " | ".join(f"{f:g} Hz" for f in frequencies) + " |")
        print("|---|" + "---|" * len(frequencies))
        for dF in amplitudes:
            cols = []
            for f in frequencies:
                v = grid.get((w, dF, f), [])
                cols.append(f"{statistics.median(b for b, _ in v):.3f} at "
                            f"{statistics.median(a for _, a in v):.2f} g ({len(v)})" if v else "-")
            print(f"| {dF / 1e3:g} | " + " | ".join(cols) + " |")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(widths), figsize=(5.5 * len(widths), 4.2), squeeze=False)
        for ax, w in zip(axes[0], widths):
            for k, dF in enumerate(amplitudes):
                pts = sorted((statistics.median(a for _, a in grid[(w, dF, f)]),
                              statistics.median(b for b, _ in grid[(w, dF, f)]))
                             for f in frequencies if (w, dF, f) in grid)
                if pts:
                    ax.plot(*zip(*pts), "o-", color=f"C{k}", label=f"dF = {dF / 1e3:g} kN")
            ax.axvline(1.4, color="0.5", ls=":", lw=0.8, label="paper: transition near 1.4 g")
            ax.set_title(f"{'partially' if w < 1 else 'fully'} confined: median of the beds "
                         "(20, 30, 40 Hz joined)", fontsize=9)
            ax.set_xlabel("sleeper acceleration amplitude at the load frequency, g")
            ax.set_ylabel("settlement speed B (mm per e-fold of cycles)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"\nplot: {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
