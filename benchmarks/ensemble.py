"""Convergence in the time step over a seed ensemble, not over one chaotic run.

One run of a granular bed is chaotic: two time steps (or two round-offs) give settlement
curves that part by the run-to-run spread (``benchmarks/speed_error.py``), so one run
cannot say whether a time step is converged. This study runs the same scene for several
seeds at each time step, all scenes as one batch (the time step and the seed are run-time
values), and compares the ensembles: the mean settlement curve per cycle and its standard
error, and the log-law ``B`` of each run, its mean and standard error.

    python benchmarks/ensemble.py [--scene assets/scenes/quick.toml] [--seeds 8]
        [--cycles 20] [--dt 2e-6 5e-7] [--skip-seeds K ...] [--json runs/ensemble.json]
        [--plot FIG.png]

The first ``--dt`` is the one under test, the last the reference. ``--skip-seeds`` leaves
seeds out of every time step's ensemble (a bed that cannot be set up at one of the steps
stops the whole batch: the error names it); the output says which were left out.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from analysis.settlement import fit_log_law  # noqa: E402
from tigrain.scene import load_scene  # noqa: E402
from tigrain.simulation import SampleLog, Simulation  # noqa: E402


def ensemble_stats(h: np.ndarray) -> dict:
    """``h`` (runs, cycles), m: mean curve, its standard error, and B of each run."""
    n = np.arange(1, h.shape[1] + 1)
    b = np.array([fit_log_law(n, row).B for row in h])
    k = len(h)
    return {"mean": h.mean(axis=0), "se": h.std(axis=0, ddof=1) / np.sqrt(k),
            "B": b, "B_mean": float(b.mean()), "B_se": float(b.std(ddof=1) / np.sqrt(k))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "quick.toml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--cycles", type=int, default=20)
    ap.add_argument("--dt", type=float, nargs="+", default=[2e-6, 5e-7])
    ap.add_argument("--skip-seeds", type=int, nargs="+", default=[], metavar="K")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args(argv)

    seeds = [k for k in range(1, args.seeds + 1) if k not in args.skip_seeds]
    cases = [(dt, seed) for dt in args.dt for seed in seeds]
    scenes = [load_scene(args.scene, [*args.overrides, f"seed={seed}", f"solver.dt={dt!r}",
                                      "record.openings=false"]) for dt, seed in cases]
    log = SampleLog(len(scenes))
    t0 = time.perf_counter()
    sim = Simulation(scenes, observer=log)
    sim.setup()
    sim.load_cycles(args.cycles)
    wall = time.perf_counter() - t0
    h = np.array([log.cycles(s)["settlement"] for s in range(len(scenes))])  # m
    stats = {dt: ensemble_stats(h[[i for i, c in enumerate(cases) if c[0] == dt]])
             for dt in args.dt}
    ref = stats[args.dt[-1]]
    span = float(np.ptp(ref["mean"]))
    left_out = (f" (seeds {', '.join(map(str, args.skip_seeds))} left out)"
                if args.skip_seeds else "")
    print(f"{len(seeds)} seeds{left_out} x {len(args.dt)} time steps, {args.cycles} cycles, "
          f"one batch: {wall:.0f} s wall")
    print("| dt (s) | final settlement, mean +- se (mm) | median (mm) | run-to-run spread / "
          "range | mean curve vs reference, RMS / range | B mean +- se (mm) | median B (mm) | "
          "B vs reference |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for dt in args.dt:
        st = stats[dt]
        hs = h[[i for i, c in enumerate(cases) if c[0] == dt]]
        spread = float(np.sqrt(((hs - st["mean"]) ** 2).mean()) / span)
        diff = float(np.sqrt(((st["mean"] - ref["mean"]) ** 2).mean()) / span)
        db = st["B_mean"] - ref["B_mean"]
        se_db = float(np.hypot(st["B_se"], ref["B_se"]))
        rows.append({"dt": dt, "seeds": seeds, "settlement_mm": (1e3 * hs).tolist(),
                     "B_mm": (1e3 * st["B"]).tolist(), "spread": spread,
                     "mean_curve_error": diff, "B_mean_mm": 1e3 * st["B_mean"],
                     "B_se_mm": 1e3 * st["B_se"], "B_diff_mm": 1e3 * db,
                     "B_diff_se_mm": 1e3 * se_db})
        print(f"| {dt:g} | {1e3 * st['mean'][-1]:.3f} +- {1e3 * st['se'][-1]:.3f} | "
              f"{1e3 * np.median(hs[:, -1]):.3f} | {spread:.1%} | {diff:.1%} | "
              f"{1e3 * st['B_mean']:.3f} +- {1e3 * st['B_se']:.3f} | "
              f"{1e3 * np.median(st['B']):.4f} | {1e3 * db:+.3f} +- {1e3 * se_db:.3f} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"scene": args.scene, "cycles": args.cycles,
                                         "overrides": args.overrides,
                                         "skipped_seeds": args.skip_seeds,
                                         "wall_s": wall, "rows": rows}, indent=1))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = np.arange(1, args.cycles + 1)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for k, dt in enumerate(args.dt):
            st = stats[dt]
            hs = h[[i for i, c in enumerate(cases) if c[0] == dt]]
            color = f"C{k}"
            ax[0].plot(n, 1e3 * hs.T, color=color, alpha=0.25, lw=0.8)
            ax[0].plot(n, 1e3 * st["mean"], color=color, lw=2, label=f"dt {dt:g} s: mean")
            ax[0].fill_between(n, 1e3 * (st["mean"] - st["se"]), 1e3 * (st["mean"] + st["se"]),
                               color=color, alpha=0.3)
            ax[1].errorbar([k], [1e3 * st["B_mean"]], yerr=[1e3 * st["B_se"]], fmt="o",
                           color=color, capsize=4)
            ax[1].plot(np.full(len(st["B"]), k) + 0.15, 1e3 * st["B"], ".", color=color)
        ax[0].set(xlabel="cycle n", ylabel="settlement (mm)", xscale="log",
                  title=f"{len(seeds)} seeds a time step (thin: single runs)")
        ax[0].legend()
        ax[1].set(xticks=range(len(args.dt)), xticklabels=[f"dt {d:g}" for d in args.dt],
                  ylabel="B (mm)", title="B of each run; mean +- standard error")
        fig.suptitle(f"{Path(args.scene).name}: time-step convergence over a seed ensemble")
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
