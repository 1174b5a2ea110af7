"""What the symmetry plane's tangential dashpot does to a loaded bed.

Under the paper's sliding law the contact law with ``mu = 0`` keeps ``-gamma_t v_t``
(eqa4's sliding branch), so a symmetry plane read as "the law with mu = 0"
(``contact.symmetry_dashpot = true``, the default) carries a viscous shear; read as a
symmetry condition (``false``) it carries none. This study sets up each seed's bed once
(deposition and static load, with the dashpot: the default), loads the same bed with
each setting, and reports per setting the settlement after the first and the last
cycle, ``B`` of the log law, the median peak acceleration, and over one more cycle the
symmetry plane's shear: the mean over 100 snapshots of the sum of ``|F_t|`` of its
contacts, beside the sum of their ``F_n``; and the paired differences over the beds
(``ensemble.paired_differences``).

    python -m benchmarks.symmetry_shear [--scene assets/scenes/partial.toml] [--seeds 12]
        [--first-seed 1] [--cycles 10] [--set key=value ...] [--json runs/symmetry.json]
    python -m benchmarks.symmetry_shear --setups false [--seeds 12] [--first-seed 1]

The two settings are two compiled layouts; the batch of seeds runs in each. ``--setups
SETTING`` sets up each seed's bed alone (deposition and static load) with that setting
and says which came to rest and which stopped with the static-load error (the
self-excited cycle of ``docs/model.md``).

Its numbers: docs/model.md, 'The symmetry plane: `contact.symmetry_dashpot`' (and
README.md, 'Model choices').
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from analysis.settlement import fit_log_law
from benchmarks.ensemble import paired_differences
from tigrain.engine import SYMMETRY, Engine
from tigrain.errors import SimulationError
from tigrain.scene import load_scene
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]

SETTINGS = (True, False)  # the default first: it sets the beds up


def plane_shear(sim: Simulation, period: float, dt: float, samples: int = 100):
    """Over one more load cycle: per scene, the mean over ``samples`` snapshots of the sum
    of |F_t| and of F_n on the symmetry plane's contacts, N."""
    n = sim.layout.n_grains
    steps = max(int(round(period / dt / samples)), 1)
    out = np.zeros((len(sim.states), 2))
    for _ in range(samples):
        sim.step(steps, dt)
        for s in range(len(sim.states)):
            snap = sim.snapshot(s)
            on = snap.contact_pairs[:, 1] == n + SYMMETRY
            out[s] += np.abs(snap.contact_ft[on]).sum(), snap.contact_fn[on].sum()
    return out / samples


def setups(scene: str, overrides: list[str], seeds: list[int], setting: str) -> int:
    """Set up each seed's bed alone with ``contact.symmetry_dashpot = setting``."""
    failed = []
    for seed in seeds:
        sc = load_scene(scene, [*overrides, f"seed={seed}", "record.openings=false",
                                f"contact.symmetry_dashpot={setting}"])
        t0 = time.perf_counter()
        try:
            Simulation(sc).setup()
            print(f"seed {seed}: at rest ({time.perf_counter() - t0:.0f} s)", flush=True)
        except SimulationError as exc:
            failed.append(seed)
            text = str(exc)
            print(f"seed {seed}: stopped: {text[text.find('at the end'):].split(';')[0]}",
                  flush=True)
    print(f"symmetry_dashpot = {setting}: {len(seeds) - len(failed)} of {len(seeds)} beds "
          f"came to rest; stopped: {failed}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "partial.toml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=10)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--setups", choices=("true", "false"))
    args = ap.parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    if args.setups:
        return setups(args.scene, args.overrides, seeds, args.setups)
    t0 = time.perf_counter()
    results, state = {}, None
    for dashpot in SETTINGS:
        scenes = [load_scene(args.scene, [*args.overrides, f"seed={seed}",
                                          "record.openings=false",
                                          f"contact.symmetry_dashpot={str(dashpot).lower()}"])
                  for seed in seeds]
        log = SampleLog(len(scenes))
        sim = Simulation(scenes, observer=log)
        if state is None:
            sim.setup()
            state = sim.state()
        else:
            sim.restore_state(*state, source="the beds set up with the first setting")
        sim.load_cycles(args.cycles)
        h = np.array([log.cycles(s)["settlement"] for s in range(len(scenes))])
        n = np.arange(1, h.shape[1] + 1)
        a_peak = [float(np.median(log.cycles(s)["peak_acceleration"]))
                  for s in range(len(scenes))]
        sc = scenes[0]
        shear = plane_shear(sim, 1.0 / sc.load.frequency, sim.params[0, Engine.P_DT])
        results[dashpot] = {"h_mm": (1e3 * h).tolist(),
                            "B_mm": [1e3 * fit_log_law(n, row).B for row in h],
                            "a_peak_g": a_peak, "shear_N": shear[:, 0].tolist(),
                            "normal_N": shear[:, 1].tolist()}
        del sim
    wall = time.perf_counter() - t0

    def row(name, key, pick):
        x = {d: np.array([pick(v) for v in results[d][key]]) for d in SETTINGS}
        mean, se = paired_differences(x[False], x[True])
        print(f"{name:<30} {x[True].mean():10.4f} {x[False].mean():10.4f} "
              f"{mean:+10.4f} +- {se:.4f}")

    print(f"{len(seeds)} beds (seeds {seeds[0]}-{seeds[-1]}), {args.cycles} cycles, "
          f"{' '.join(args.overrides) or 'scene defaults'}; wall {wall:.0f} s")
    print(f"{'(means over beds)':<30} {'dashpot':>10} {'none':>10} "
          f"{'none - dashpot':>14} +- se")
    row("settlement, cycle 1 (mm)", "h_mm", lambda v: v[0])
    row(f"settlement, cycle {args.cycles} (mm)", "h_mm", lambda v: v[-1])
    row("B (mm)", "B_mm", lambda v: v)
    row("peak acceleration (g)", "a_peak_g", lambda v: v)
    row("plane's sum |F_t| (N)", "shear_N", lambda v: v)
    row("plane's sum F_n (N)", "normal_N", lambda v: v)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"scene": args.scene, "overrides": args.overrides,
                                         "seeds": seeds, "cycles": args.cycles,
                                         "wall_s": wall,
                                         "results": {str(d).lower(): results[d]
                                                     for d in SETTINGS}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
