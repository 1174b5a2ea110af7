"""Convergence in the time step (or another setting) over a seed ensemble, not over one
chaotic run.

One run of a granular bed is chaotic: two time steps (or two round-offs) give settlement
curves that part by the run-to-run spread, so one run
cannot say whether a time step is converged. This study runs the same scene for several
seeds at each time step, all scenes as one batch (the time step and the seed are run-time
values), and compares the ensembles: the mean settlement curve per cycle and its standard
error, and the log-law ``B`` of each run, its mean and standard error.

    python -m benchmarks.ensemble [--scene assets/scenes/quick.toml] [--seeds 8]
        [--cycles 20] [--first-seed 1] [--dt 2e-6 5e-7 | --variant KEY=V[,KEY=V] ...]
        [--skip-seeds K ...] [--same-beds [loaded|deposited]] [--json runs/ensemble.json]
        [--plot FIG.png]
    python -m benchmarks.ensemble --combine A.json B.json ... [--json ALL.json] [--plot FIG.png]

The first ``--dt`` is the one under test, the last the reference. ``--variant`` (repeated)
names the variants by their overrides instead, e.g. ``--variant solver.dt=2e-6 --variant
contact.c_n=500,contact.c_t=500,solver.dt=1e-6`` (run-time keys only: the variants are one
batch of one compiled layout). ``--skip-seeds`` leaves seeds out of every variant's
ensemble (a bed that cannot be set up at one of the steps stops the whole batch: the error
names it); the output says which were left out. With ``--set protocol.settle_damping=0.7``
such a bed is damped instead of stopping the batch; the output names the seeds whose set-up
was damped.

``--same-beds`` pairs the runs: each seed's bed is deposited and statically loaded once, at
the first variant's settings, and every variant loads that same bed. The bed-to-bed
spread then drops out of the differences between variants: what is left is the load's own
spread (the chaos of one bed) and the variant's effect. ``--same-beds deposited`` shares
the deposited bed only: each variant settles it again (to the deposition criterion, at
once for a bed already at rest), places its sleeper and carries its own static load, which
a variant of the contact stiffness needs (a statically loaded bed's overlaps, taken over
by stiffer contacts, throw the sleeper up: ``benchmarks/stiffness_takeover.py``). The
output adds, per variant, the mean paired difference to the reference of the final
settlement and of ``B``, with their standard errors, and the largest difference of one
bed's first-cycle settlement: in the first cycle the runs of one bed have not yet parted
by chaos, so it shows the variant's own error.

Seeds ``--first-seed`` .. ``--first-seed + --seeds - 1`` run. Parts of one study run as
separate processes (a seed range each, ``TIGRAIN_THREADS=1``) and are joined with
``--combine``, which checks that the parts agree on scene, overrides, cycles, variants
and pairing, and reports the union of their seeds as one ensemble.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from analysis.settlement import fit_log_law
from tigrain.scene import load_scene
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def ensemble_stats(h: np.ndarray) -> dict:
    """``h`` (runs, cycles), m: mean curve, its standard error, and B of each run."""
    n = np.arange(1, h.shape[1] + 1)
    b = np.array([fit_log_law(n, row).B for row in h])
    k = len(h)
    return {"mean": h.mean(axis=0), "se": h.std(axis=0, ddof=1) / np.sqrt(k),
            "B": b, "B_mean": float(b.mean()), "B_se": float(b.std(ddof=1) / np.sqrt(k))}


def tile_state(state, times: int, shapes: dict):
    """A :meth:`Simulation.state` of K scenes repeated ``times`` times along the scene
    axis (scenes ``j K + k`` all hold bed ``k``). ``shapes``: the target engine's field
    shapes; a field that has no scene axis there (a placeholder of a feature compiled
    off) is left as it is."""
    fields, params, host = state
    tiled = {k: np.concatenate([v] * times) if shapes[k][0] == times * len(v) else v
             for k, v in fields.items()}
    return tiled, np.concatenate([params] * times), [dict(h) for h in host] * times


def paired_differences(x: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of ``x - ref`` over beds (both per bed, same order)."""
    d = np.asarray(x) - np.asarray(ref)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))


def time_step(variant: list[str]) -> float | None:
    """The time step of a variant that sets the time step alone, else None."""
    if len(variant) == 1 and variant[0].startswith("solver.dt="):
        return float(variant[0].split("=", 1)[1])
    return None


def label(variant: list[str]) -> str:
    """A variant's name: ``dt 2e-06`` for a time step alone, else its overrides."""
    dt = time_step(variant)
    return ", ".join(variant) if dt is None else f"dt {dt:g}"


def run(scene: str, overrides: list[str], seeds: list[int], variants: list[list[str]],
        cycles: int, same_beds: str | None
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Settlement per cycle (m), shape (len(variants), len(seeds), cycles), the sleeper's
    height over the first cycle, relative to its start (m, (variants, seeds, samples of a
    cycle)), each run's median peak acceleration over its cycles (g, (variants, seeds)), the
    wall time and the seeds whose set-up ``protocol.settle_damping`` damped (in any
    variant). Scene ``j K + k`` of the batch is variant ``j`` of seed
    ``k``."""
    scenes = [load_scene(scene, [*overrides, f"seed={seed}", *variant,
                                 "record.openings=false"])
              for variant in variants for seed in seeds]
    log = SampleLog(len(scenes))
    t0 = time.perf_counter()
    sim = Simulation(scenes, observer=log)
    if same_beds:
        beds = Simulation(scenes[:len(seeds)], observer=SampleLog(len(seeds)))
        if same_beds == "loaded":
            beds.setup()
        else:
            beds.deposit()
        shapes = {k: v.shape for k, v in sim.engine.state_arrays().items()}
        sim.restore_state(*tile_state(beds.state(), len(variants), shapes),
                          source=f"the beds set up with {label(variants[0])}")
        del beds
    if same_beds != "loaded":
        sim.setup()  # deposited beds: settled again at once, then each variant's sleeper
    damped = sorted({scenes[k].seed for k, st in enumerate(sim.states)
                     if "damped_from" in st.deposition or "damped_from" in st.static})
    sim.load_cycles(cycles)
    wall = time.perf_counter() - t0
    h = np.array([log.cycles(s)["settlement"] for s in range(len(scenes))])
    a_peak = np.array([np.median(log.cycles(s)["peak_acceleration"])
                       for s in range(len(scenes))])
    spc = scenes[0].record.samples_per_cycle
    y1 = np.array([log.channels(s)["sleeper_y"][:spc] - sim.states[s].y0
                   for s in range(len(scenes))])
    shape = (len(variants), len(seeds), -1)
    return (h.reshape(shape), y1.reshape(shape), a_peak.reshape(len(variants), -1), wall,
            damped)


#: what the parts of a combined study must agree on
STUDY_KEYS = ("scene", "overrides", "cycles", "variants", "same_beds")


def combine(paths: list[Path]) -> tuple[dict, np.ndarray]:
    """Join the ``--json`` outputs of parts of one study: (study, h in m)."""
    missing = [str(p) for p in paths if not Path(p).is_file()]
    if missing:
        raise SystemExit(f"no such part: {', '.join(missing)}")
    parts = [json.loads(Path(p).read_text()) for p in paths]
    for p, part in zip(paths[1:], parts[1:]):
        for key in STUDY_KEYS:
            if part.get(key) != parts[0].get(key):
                raise SystemExit(f"{p}: {key} = {part.get(key)!r}, but {paths[0]} has "
                                 f"{parts[0].get(key)!r}; not parts of one study")
    seeds = [s for part in parts for s in part["seeds"]]
    if len(set(seeds)) != len(seeds):
        raise SystemExit(f"the parts share seeds: {sorted(seeds)}")
    study = {k: parts[0][k] for k in STUDY_KEYS}
    study.update(seeds=seeds, skipped_seeds=sorted({s for part in parts
                                                    for s in part["skipped_seeds"]}),
                 wall_s=[part["wall_s"] for part in parts], parts=[str(p) for p in paths])
    h = np.concatenate([1e-3 * np.array(part["h_mm"]) for part in parts], axis=1)
    if all("damped_seeds" in part for part in parts):
        study["damped_seeds"] = sorted(s for part in parts for s in part["damped_seeds"])
    if all("a_peak_g" in part for part in parts):
        study["a_peak_g"] = np.concatenate([part["a_peak_g"] for part in parts], axis=1).tolist()
    if all("y1_um" in part for part in parts):
        study["y1"] = np.concatenate([1e-6 * np.array(part["y1_um"]) for part in parts], axis=1)
    return study, h


def dt_trend(x: np.ndarray, dts: list[float]) -> tuple[float, float]:
    """Slope (per second of dt) and its standard error of ``x`` (steps, beds) in the time
    step, each bed its own level (least squares with bed effects): the steps' common
    trend, from every run at once rather than from one pair of steps."""
    x = np.asarray(x, dtype=float)
    d = np.asarray(dts, dtype=float)[:, None] - np.mean(dts)
    X = np.broadcast_to(d, x.shape)
    y = x - x.mean(axis=0)
    slope = float((X * y).sum() / (X * X).sum())
    dof = x.size - x.shape[1] - 1
    se = float(np.sqrt(((y - slope * X) ** 2).sum() / dof / (X * X).sum()))
    return slope, se


def first_cycle_trajectory(y1: np.ndarray, variants: list[list[str]], names: list[str],
                           rows: list[dict]) -> None:
    """Print each variant's difference from the reference of the sleeper's height over the
    first cycle (the runs of one bed before chaos parts them: the RMS over a bed's samples,
    the median over beds, so that a bed whose runs part within the cycle does not decide
    it), and, for time steps alone, the order ``p`` of ``error ~ dt^p`` between
    neighbouring steps."""
    rms = [float(np.median(np.sqrt(((y - y1[-1]) ** 2).mean(axis=1)))) for y in y1[:-1]]
    scale = float(np.median(np.sqrt((y1[-1] ** 2).mean(axis=1))))
    print(f"\nFirst cycle, the sleeper's height against {names[-1]} (median over beds of "
          f"the RMS over a bed's samples; the reference's own {1e6 * scale:.2f} um):")
    print("| variant | difference (um) | relative | order from the next step |")
    print("|---|---|---|---|")
    dts = [time_step(v) for v in variants]
    by_dt = sorted((dt, e) for dt, e in zip(dts, rms) if dt is not None)
    for k, (row, e) in enumerate(zip(rows, rms)):
        order = ""
        smaller = [(d, r) for d, r in by_dt if dts[k] is not None and d < dts[k]]
        if smaller and e > 0 and smaller[-1][1] > 0:
            d2, e2 = smaller[-1]
            order = f"{np.log(e / e2) / np.log(dts[k] / d2):.2f}"
        row["cycle1_rms_um"] = 1e6 * e
        print(f"| {row['label']} | {1e6 * e:.4f} | {e / scale:.3%} | {order} |")


def report(study: dict, h: np.ndarray, json_path: Path | None, plot: Path | None,
           trend_max_dt: float | None = None) -> None:
    """Print the tables (and write the JSON and the plot) of an ensemble study."""
    variants, seeds, cycles = study["variants"], study["seeds"], study["cycles"]
    names = [label(v) for v in variants]
    stats = [ensemble_stats(h[j]) for j in range(len(variants))]
    ref = stats[-1]
    span = float(np.ptp(ref["mean"]))
    left_out = (f" (seeds {', '.join(map(str, study['skipped_seeds']))} left out)"
                if study["skipped_seeds"] else "")
    pairing = (f", same {study['same_beds']} beds (set up with {names[0]})"
               if study["same_beds"] else "")
    walls = study["wall_s"] if isinstance(study["wall_s"], list) else [study["wall_s"]]
    print(f"{len(seeds)} seeds{left_out} x {len(variants)} variants, {cycles} cycles"
          f"{pairing}: {' + '.join(f'{w:.0f}' for w in walls)} s wall")
    if study.get("damped_seeds"):
        print("set-ups damped by protocol.settle_damping: seeds "
              + ", ".join(map(str, study["damped_seeds"])))
    print("| variant | final settlement, mean +- se (mm) | median (mm) | run-to-run spread / "
          "range | mean curve vs reference, RMS / range | B mean +- se (mm) | median B (mm) | "
          "B vs reference | median peak a (g) |")
    print("|---|---|---|---|---|---|---|---|---|")
    a_peak = np.array(study["a_peak_g"]) if "a_peak_g" in study else None
    rows = []
    for j, (name, variant, hs, st) in enumerate(zip(names, variants, h, stats)):
        spread = float(np.sqrt(((hs - st["mean"]) ** 2).mean()) / span)
        diff = float(np.sqrt(((st["mean"] - ref["mean"]) ** 2).mean()) / span)
        db = st["B_mean"] - ref["B_mean"]
        se_db = float(np.hypot(st["B_se"], ref["B_se"]))
        rows.append({"variant": variant, "label": name,
                     "settlement_mm": (1e3 * hs[:, -1]).tolist(),
                     "B_mm": (1e3 * st["B"]).tolist(), "spread": spread,
                     "mean_curve_error": diff, "B_mean_mm": 1e3 * st["B_mean"],
                     "B_se_mm": 1e3 * st["B_se"], "B_diff_mm": 1e3 * db,
                     "B_diff_se_mm": 1e3 * se_db})
        print(f"| {name} | {1e3 * st['mean'][-1]:.3f} +- {1e3 * st['se'][-1]:.3f} | "
              f"{1e3 * np.median(hs[:, -1]):.3f} | {spread:.1%} | {diff:.1%} | "
              f"{1e3 * st['B_mean']:.3f} +- {1e3 * st['B_se']:.3f} | "
              f"{1e3 * np.median(st['B']):.4f} | {1e3 * db:+.3f} +- {1e3 * se_db:.3f} | "
              f"{'-' if a_peak is None else f'{np.median(a_peak[j]):.2f}'} |")
    if study["same_beds"]:
        h_ref = h[-1, :, -1]
        print(f"\nPaired by bed, against {names[-1]} (mean final settlement "
              f"{1e3 * h_ref.mean():.3f} mm, mean B {1e3 * ref['B_mean']:.3f} mm):")
        first_ref = h[-1, :, 0]
        print("| variant | final settlement - reference, mean +- se (mm) | relative | "
              "B - reference, mean +- se (mm) | relative | cycle 1: largest bed's "
              "difference (um) | over mean cycle-1 settlement |")
        print("|---|---|---|---|---|---|---|")
        for row, hs, st in zip(rows[:-1], h, stats):
            dh, se_h = paired_differences(hs[:, -1], h_ref)
            db, se_b = paired_differences(st["B"], ref["B"])
            d1 = float(np.abs(hs[:, 0] - first_ref).max())
            row.update({"paired_final_diff_mm": 1e3 * dh, "paired_final_diff_se_mm": 1e3 * se_h,
                        "paired_B_diff_mm": 1e3 * db, "paired_B_diff_se_mm": 1e3 * se_b,
                        "cycle1_max_diff_um": 1e6 * d1})
            print(f"| {row['label']} | {1e3 * dh:+.3f} +- {1e3 * se_h:.3f} | "
                  f"{dh / h_ref.mean():+.1%} +- {se_h / h_ref.mean():.1%} | "
                  f"{1e3 * db:+.3f} +- {1e3 * se_b:.3f} | "
                  f"{db / ref['B_mean']:+.1%} +- {se_b / ref['B_mean']:.1%} | "
                  f"{1e6 * d1:.3f} | {d1 / first_ref.mean():.2%} |")
        dts = [time_step(v) for v in variants]
        if None not in dts and len(dts) > 2:
            use = [k for k, dt in enumerate(dts) if trend_max_dt is None or dt <= trend_max_dt]
            which = (f"all {len(dts)} steps" if len(use) == len(dts) else
                     f"the {len(use)} steps up to {trend_max_dt:g} s")
            for k in use[:-1]:  # each step under test against the reference, by the trend
                span = dts[k] - dts[-1]
                print(f"\nTrend in the time step over {which}, each bed its own level: "
                      f"{names[k]} against {names[-1]}, from the fitted slope:")
                for what, x, mean in (("final settlement", h[use, :, -1], h_ref.mean()),
                                      ("B", np.array([stats[j]["B"] for j in use]),
                                       ref["B_mean"])):
                    slope, se = dt_trend(x, [dts[j] for j in use])
                    print(f"- {what}: {1e3 * slope * span:+.3f} +- {1e3 * se * span:.3f} mm "
                          f"({slope * span / mean:+.1%} +- {se * span / mean:.1%}; two "
                          f"standard errors {(slope - 2 * se) * span / mean:+.1%} to "
                          f"{(slope + 2 * se) * span / mean:+.1%})")
                    rows[k][f"trend_{what.replace(' ', '_')}_mm"] = [1e3 * slope * span,
                                                                     1e3 * se * span]
        if "y1" in study:
            first_cycle_trajectory(study["y1"], variants, names, rows)
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        out = {k: v for k, v in study.items() if k != "y1"}
        if "y1" in study:
            out["y1_um"] = (1e6 * study["y1"]).tolist()
        json_path.write_text(json.dumps({**out, "h_mm": (1e3 * h).tolist(), "rows": rows},
                                        indent=1))
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = np.arange(1, cycles + 1)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for k, (name, hs, st) in enumerate(zip(names, h, stats)):
            color = f"C{k}"
            ax[0].plot(n, 1e3 * hs.T, color=color, alpha=0.25, lw=0.8)
            ax[0].plot(n, 1e3 * st["mean"], color=color, lw=2, label=f"{name}: mean")
            ax[0].fill_between(n, 1e3 * (st["mean"] - st["se"]), 1e3 * (st["mean"] + st["se"]),
                               color=color, alpha=0.3)
            ax[1].errorbar([k], [1e3 * st["B_mean"]], yerr=[1e3 * st["B_se"]], fmt="o",
                           color=color, capsize=4)
            ax[1].plot(np.full(len(st["B"]), k) + 0.15, 1e3 * st["B"], ".", color=color)
        if study["same_beds"]:  # each bed's B across the variants
            ax[1].plot(np.arange(len(names)) + 0.15, 1e3 * np.array([st["B"] for st in stats]),
                       color="0.5", alpha=0.3, lw=0.6)
        beds = (f"the same {study['same_beds']} beds" if study["same_beds"] else "own beds")
        ax[0].set(xlabel="cycle n", ylabel="settlement (mm)", xscale="log",
                  title=f"{len(seeds)} seeds a variant, {beds}; thin: single runs")
        ax[0].legend(fontsize=8)
        ax[1].set(xticks=range(len(names)), ylabel="B (mm)",
                  title="B of each run; mean +- standard error")
        ax[1].set_xticklabels(names, rotation=15, ha="right", fontsize=8)
        fig.suptitle(f"{Path(study['scene']).name}: convergence over a seed ensemble")
        fig.tight_layout()
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=110)
        print(f"plot: {plot}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "quick.toml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=20)
    ap.add_argument("--dt", type=float, nargs="+",
                    help="time steps, the first under test, the last the reference "
                         "(default 2e-6 5e-7)")
    ap.add_argument("--variant", action="append", metavar="KEY=V[,KEY=V]",
                    help="a variant by its overrides (repeat; instead of --dt)")
    ap.add_argument("--skip-seeds", type=int, nargs="+", default=[], metavar="K")
    ap.add_argument("--same-beds", nargs="?", const="loaded", choices=("loaded", "deposited"),
                    help="load each seed's one bed (set up as the first variant) in every "
                         "variant: statically loaded (default) or only deposited")
    ap.add_argument("--combine", type=Path, nargs="+", metavar="JSON",
                    help="join the --json outputs of parts of one study instead of running")
    ap.add_argument("--trend-max-dt", type=float, metavar="DT",
                    help="fit the trend in the time step over the steps up to DT only (a "
                         "step past the integrator's range would bend it)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args(argv)

    if args.combine:
        study, h = combine(args.combine)
    else:
        if args.dt and args.variant:
            ap.error("--dt and --variant exclude each other")
        variants = ([v.split(",") for v in args.variant] if args.variant else
                    [[f"solver.dt={dt!r}"] for dt in (args.dt or [2e-6, 5e-7])])
        if args.cycles < 3:
            ap.error("--cycles: at least 3 (the log law's fit of each run)")
        if len(variants) < 2:
            ap.error("a study needs two variants or more (the last is the reference)")
        seeds = [k for k in range(args.first_seed, args.first_seed + args.seeds)
                 if k not in args.skip_seeds]
        h, y1, a_peak, wall, damped = run(args.scene, args.overrides, seeds, variants,
                                          args.cycles, args.same_beds)
        study = {"scene": args.scene, "overrides": args.overrides, "cycles": args.cycles,
                 "variants": variants, "same_beds": args.same_beds, "seeds": seeds,
                 "skipped_seeds": args.skip_seeds, "wall_s": wall, "y1": y1,
                 "a_peak_g": a_peak.tolist(), "damped_seeds": damped}
    report(study, h, args.json, args.plot, args.trend_max_dt)
    return 0


if __name__ == "__main__":
    sys.exit(main())
