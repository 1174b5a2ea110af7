"""Speed against error: settlement, B and permanent contacts against a converged reference.

Every variant starts from the same bed (deposited and statically loaded once at the
scene's defaults, cached like ``tigrain bench``) and runs the same load cycles in its own
process (one thread), so that wall times compare and f32 gets its own Taichi runtime.
The reference is the smallest time step tried, in f64, at the scene's stiffness (a
stiffer reference would mix the stiffness's own effect into every time-step error; the
stiffness is a variant of its own). Errors:

* settlement: RMS over the cycles of ``h(n) - h_ref(n)``, over the range of ``h_ref``;
* B: ``|B - B_ref| / |B_ref|`` of the log-law fits over all cycles;
* permanent contacts: RMS of ``z(n) - z_ref(n)`` over the mean of ``z_ref``.

    python benchmarks/speed_error.py --scene assets/scenes/quick.toml --cycles 20 \\
        --json runs/speed_error_quick.json --plot docs/figures/speed_error_quick.png

A granular bed is chaotic: two runs that differ in round-off part ways after enough
contacts open and close, so errors grow with the number of cycles for every variant;
the comparison is over a fixed number of cycles from one state.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from apps.speed_error import DEFAULTS, REFERENCE, errors, run_variant, settled_bed  # noqa: E402

#: name -> overrides on top of the scene; the first is the reference.
VARIANTS = {
    REFERENCE[0]: REFERENCE[1],
    "verlet dt 5e-7": ["solver.dt=5e-7"],
    "verlet dt 1e-6": ["solver.dt=1e-6"],
    DEFAULTS[0]: DEFAULTS[1],
    "verlet dt 4e-6": ["solver.dt=4e-6"],
    "gear 4 dt 2e-6": ["solver.integrator=gear", "solver.gear_values=4"],
    "gear 5 dt 2e-6": ["solver.integrator=gear", "solver.gear_values=5"],
    "gear 5 dt 1e-6": ["solver.integrator=gear", "solver.gear_values=5", "solver.dt=1e-6"],
    "verlet f32 dt 2e-6": ["solver.precision=f32"],
    "c_n 2000 (softer)": ["contact.c_n=2000", "contact.c_t=2000"],
    "c_n 500 (stiffer), dt 1e-6": ["contact.c_n=500", "contact.c_t=500", "solver.dt=1e-6"],
    "skin 0.1 r (rebuild often)": ["solver.skin=0.1"],
    "skin 0.6 r (rebuild rarely)": ["solver.skin=0.6"],
}


def plot(records, scene_name: str, cycles: int, path) -> None:
    """Error against wall time, one panel a measure; the reference is records[0]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = records[0]
    markers = "osD^v<>ph*X"
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
    for ax, key, label in zip(axes, ("settlement_error", "B_error", "permanent_error"),
                              ("settlement h(n), RMS / range", "B, relative",
                               "permanent contacts z(n), RMS / mean")):
        for k, rec in enumerate(records[1:]):
            ax.scatter(rec["wall_s"], max(rec[key], 1e-4), color=f"C{k % 10}",
                       marker=markers[k % len(markers)], label=rec["variant"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time (s)")
        ax.set_title(f"error of {label}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle(f"{scene_name}: {cycles} cycles from one bed, against {ref['variant']} "
                 f"({ref['wall_s']:.0f} s)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"plot: {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "quick.toml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--cycles", type=int, default=20)
    ap.add_argument("--only", action="append", help="run only variants whose name has this")
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--from-json", help="only plot the records of an earlier --json")
    args = ap.parse_args(argv)
    if args.from_json:
        records = json.loads(Path(args.from_json).read_text())
        plot(records, Path(args.scene).name, records[0]["cycles"], args.plot or "speed_error.png")
        return 0

    base = [*args.overrides, "record.openings=false"]
    bed = settled_bed(args.scene, base)  # deposited once, cached
    names = [n for n in VARIANTS if not args.only or any(o in n for o in args.only)]
    ref_name = next(iter(VARIANTS))
    if ref_name not in names:
        names.insert(0, ref_name)
    results = {}
    for name in names:
        r = run_variant(args.scene, base, VARIANTS[name], args.cycles, bed)
        if "error" in r:
            print(f"{name}: failed: {r['error']}", flush=True)
            continue
        results[name] = r
        print(f"{name}: {r['wall_s']:.1f} s", flush=True)
    ref = results[ref_name]
    records = []
    print(f"\n{'variant':32s} {'wall s':>7s} {'speed-up':>8s} {'h err':>8s} {'B err':>8s} "
          f"{'z err':>8s}")
    for name, r in results.items():
        rec = {"variant": name, "overrides": VARIANTS[name], "wall_s": r["wall_s"],
               "dt": r["dt"], "cycles": args.cycles, **errors(r, ref)}
        records.append(rec)
        print(f"{name:32s} {rec['wall_s']:7.1f} {ref['wall_s'] / rec['wall_s']:8.2f} "
              f"{rec['settlement_error']:8.3f} {rec['B_error']:8.3f} "
              f"{rec['permanent_error']:8.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1))
    if args.plot:
        plot(records, Path(args.scene).name, args.cycles, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
