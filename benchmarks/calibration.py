"""Calibration study: sleeper accelerations, overlaps and cost over the paper's load range.

The paper leaves the bed thickness, ``c_n``, ``c_t`` and the sleeper mass open; they are
chosen so that (a) 20-40 Hz and 0.5-3 kN drive the sleeper to peak accelerations below and
above g, (b) mean overlaps at peak load stay well under 1 % of the grain size and (c) a
1000-cycle run stays affordable. This script measures (a)-(c) for one calibration: the
deposited bed of a scene (cached, see ``tigrain bench``) under every load of a grid, all
loads as batched scenes of one engine, a few cycles each.

    python -m benchmarks.calibration                      # the defaults (partial.toml)
    python -m benchmarks.calibration --set sleeper.mass=20 --json out.json

Per load it prints the median over cycles of the peak |a| (g), the load-frequency
harmonic amplitude of a (g), the largest mean overlap and the largest overlap over the
frames, both in % of the grain size 2 r_min, the settlement after the cycles, the fraction
of samples in which the sleeper touches no grain (lift-off), and the wall time per cycle
and scene. Results are written up in ``docs/calibration.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from tigrain.protocol.beds import settled_batch
from tigrain.scene import G, load_scene
from tigrain.protocol.observers import Observer

ROOT = Path(__file__).resolve().parents[1]


class Measure(Observer):
    """Per-scene frame overlaps, sample lift-off and cycle values."""

    def __init__(self, masses):
        n_scenes = len(masses)
        self.masses = masses
        self.mean_depth = np.zeros(n_scenes)
        self.max_depth = np.zeros(n_scenes)
        self.samples = np.zeros(n_scenes)
        self.lifted = np.zeros(n_scenes)
        self.cycles: list[list[dict]] = [[] for _ in range(n_scenes)]

    def on_frame(self, s, timeline, t, snap):
        if timeline == "time" and len(snap.contact_depth):
            self.mean_depth[s] = max(self.mean_depth[s], float(snap.contact_depth.mean()))
            self.max_depth[s] = max(self.max_depth[s], float(snap.contact_depth.max()))

    def on_samples(self, s, timeline, samples):
        if timeline == "time":
            # the grains' force on the sleeper, m (a + g) + F: zero while it flies
            support = self.masses[s] * (samples["sleeper_a"] + G) + samples["force"]
            self.samples[s] += len(support)
            self.lifted[s] += int(np.count_nonzero(np.abs(support) <= 1e-9 * samples["force"]))

    def on_cycles(self, s, n, values):
        self.cycles[s].append({k: float(v[0]) for k, v in values.items()})


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "partial.toml"))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--frequencies", type=float, nargs="+", default=[20.0, 30.0, 40.0])
    p.add_argument("--amplitudes", type=float, nargs="+", default=[500.0, 1500.0, 3000.0],
                   help="dF values, N")
    p.add_argument("--cycles", type=int, default=5)
    p.add_argument("--json", help="also write the records to this file")
    args = p.parse_args(argv)

    grid = [(f, dF) for dF in args.amplitudes for f in args.frequencies]
    scenes = [load_scene(args.scene, [*args.overrides, f"load.frequency={f}",
                                      f"load.dF={dF}", f"load.cycles={args.cycles}"])
              for f, dF in grid]
    sim, _ = settled_batch(scenes)
    obs = Measure([sc.sleeper.mass for sc in scenes])
    sim.observer = obs
    t0 = time.perf_counter()
    sim.load_cycles(args.cycles)
    wall = time.perf_counter() - t0
    size = 2.0 * scenes[0].grains.r_min
    records = []
    print(f"{scenes[0].name}: k_n {scenes[0].k_n:.3g} N/m, sleeper {scenes[0].sleeper.mass} kg, "
          f"F0 {scenes[0].load.F0} N, dt {sim.states[0].dt_load:.3g} s, {args.cycles} cycles; "
          f"{len(scenes)} batched scenes in {wall:.1f} s")
    print(f"{'f Hz':>5} {'dF N':>6} {'peak|a| g':>9} {'harm. g':>8} {'mean ov %':>9} "
          f"{'max ov %':>8} {'settle mm':>9} {'lift-off':>8}")
    for s, (f, dF) in enumerate(grid):
        cyc = obs.cycles[s]
        peak = float(np.median([c["peak_acceleration"] for c in cyc]))
        harm = float(np.median([c["acceleration_amplitude"] for c in cyc]))
        rec = {
            "frequency": f, "dF": dF, "peak_acc_g": peak, "harmonic_acc_g": harm,
            "mean_overlap_percent": 100 * obs.mean_depth[s] / size,
            "max_overlap_percent": 100 * obs.max_depth[s] / size,
            "settlement_mm": 1e3 * cyc[-1]["settlement"],
            "lift_off_fraction": obs.lifted[s] / max(obs.samples[s], 1),
            "wall_s_per_cycle_and_scene": wall / (args.cycles * len(scenes)),
            "overrides": args.overrides,
        }
        records.append(rec)
        print(f"{f:5.0f} {dF:6.0f} {peak:9.3f} {harm:8.3f} {rec['mean_overlap_percent']:9.4f} "
              f"{rec['max_overlap_percent']:8.4f} {rec['settlement_mm']:9.4f} "
              f"{rec['lift_off_fraction']:8.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
