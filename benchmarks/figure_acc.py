"""The paper's figure ``Acc`` from a folder of recordings, with the numbers docs/results.md
quotes: settlement after the last cycle, permanent contact loss and accelerations.

    tigrain sweep assets/sweeps/acc.toml -o runs/acc
    python -m benchmarks.figure_acc runs/acc -o docs/figures/acc.png
    tigrain sweep assets/sweeps/acc-seeds.toml -o runs/acc-seeds
    python -m benchmarks.figure_acc runs/acc-seeds --beds -o docs/figures/acc_beds.png

With ``--beds`` the folder holds several beds (seeds) at each frequency: the table gives,
per frequency, the mean and standard error over the beds of the final settlement, of the
log law's ``B`` and of the permanent contact loss, and each against 20 Hz paired by bed;
the figure shows each bed's ``B`` and loss against the frequency.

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
    p.add_argument("--beds", action="store_true", help="the folder holds several beds a "
                   "frequency: compare the frequencies bed by bed")
    args = p.parse_args(argv)
    if args.beds:
        return beds(Path(args.runs), Path(args.out))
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


def readings(run) -> dict:
    """Final settlement (mm), log-law B (mm), permanent contact loss (%), median harmonic
    acceleration (g) of one run."""
    from analysis.settlement import fit_log_law

    n, h = run.cycle_series("/cycles/settlement")
    _, z = run.cycle_series("/cycles/permanent_contacts")
    _, ah = run.cycle_series("/cycles/acceleration_amplitude")
    return {"final": 1e3 * h[-1], "B": 1e3 * fit_log_law(n, h).B,
            "loss": 100.0 * (z[0] - z[-1]) / z[0], "acc": float(np.median(ah))}


def beds(folder: Path, out: Path) -> int:
    table: dict = {}
    for q in sorted(folder.glob("*.rrd")):
        run = load_run(q)
        table.setdefault(float(run.scene["load.frequency"]), {})[int(run.scene["seed"])] = \
            readings(run)
    freqs = sorted(table)
    seeds = sorted(set.intersection(*(set(table[f]) for f in freqs)))
    base = freqs[0]
    print(f"{len(seeds)} beds (seeds {seeds[0]}-{seeds[-1]}) at {', '.join(f'{f:g}' for f in freqs)} Hz"
          f"; mean +- standard error over the beds; against {base:g} Hz: paired by bed")
    print("| f Hz | harmonic a g (median) | final settlement mm | B mm | permanent contact loss % "
          f"| B - B({base:g} Hz) mm (beds higher) | loss - loss({base:g} Hz) % (beds higher) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")

    def ms(x):
        x = np.asarray(x)
        return f"{x.mean():.3g} +- {x.std(ddof=1) / np.sqrt(len(x)):.2g}"

    for f in freqs:
        v = {k: [table[f][s][k] for s in seeds] for k in ("final", "B", "loss", "acc")}
        if f == base:
            d_b = d_l = "-"
        else:
            db = np.array(v["B"]) - [table[base][s]["B"] for s in seeds]
            dl = np.array(v["loss"]) - [table[base][s]["loss"] for s in seeds]
            d_b, d_l = f"{ms(db)} ({(db > 0).sum()} of {len(db)})", \
                f"{ms(dl)} ({(dl > 0).sum()} of {len(dl)})"
        print(f"| {f:g} | {np.median(v['acc']):.2f} | {ms(v['final'])} | {ms(v['B'])} | "
              f"{ms(v['loss'])} | {d_b} | {d_l} |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for key, ax, label in (("B", axes[0], "settlement speed B (mm per e-fold of cycles)"),
                           ("loss", axes[1], "permanent contact loss over the run (%)")):
        for s in seeds:
            ax.plot(freqs, [table[f][s][key] for f in freqs], "o-", color="0.6", lw=0.8, ms=3)
        ax.plot(freqs, [np.mean([table[f][s][key] for s in seeds]) for f in freqs], "o-",
                color="C3", lw=2, label=f"mean of {len(seeds)} beds")
        ax.set_xlabel("load frequency (Hz); dF = 1.5 kN")
        ax.set_ylabel(label)
        ax.set_xticks(freqs)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("figure Acc over beds: each bed (grey) at the three frequencies", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"figure: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
