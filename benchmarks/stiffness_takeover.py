"""What a statically loaded bed does when other contacts take it over.

    python -m benchmarks.stiffness_takeover [--c-n 1000 250] [--dt 5e-7] [--ms 5]

Continues the bench's cached settled bed of ``assets/scenes/partial.toml`` (deposited and
statically loaded at ``c_n`` = 1000; ``tigrain bench`` makes it) with each ``--c-n`` (and
``c_t`` alike) through :meth:`Simulation.adopt_state`, and prints how far the sleeper rises
in the first ``--ms`` milliseconds. The overlaps are taken over as they are, so stiffer
contacts push the grains apart and the sleeper up (the bed's own stiffness, the default
first ``--c-n``, shows its creep under the static load's loose criterion instead): why
``benchmarks/ensemble.py`` shares
only the deposited bed between stiffness variants (``--same-beds deposited``).

Its numbers: docs/performance.md, 'Stiffer contacts are not a convergence parameter'.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from tigrain.protocol.beds import settled_batch
from tigrain.scene import load_scene
from tigrain.protocol.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--c-n", type=float, nargs="+", default=[1000.0, 250.0])
    ap.add_argument("--dt", type=float, default=5e-7)
    ap.add_argument("--ms", type=float, default=5.0)
    args = ap.parse_args(argv)
    scene = str(ROOT / "assets" / "scenes" / "partial.toml")
    _, bed = settled_batch([load_scene(scene)])
    chunk = max(1, round(1.25e-4 / args.dt))
    for cn in args.c_n:
        sim = Simulation(load_scene(scene, [f"contact.c_n={cn}", f"contact.c_t={cn}",
                                            f"solver.dt={args.dt!r}"]))
        sim.adopt_state(bed)
        y0 = float(sim.engine.sleeper_q.to_numpy()[0, 1])
        rise = []
        for _ in range(max(1, round(args.ms * 1e-3 / (chunk * args.dt)))):
            sim.step(chunk)
            rise.append(float(sim.engine.sleeper_q.to_numpy()[0, 1]) - y0)
        rise = 1e6 * np.array(rise)
        print(f"c_n {cn:g}: the sleeper's rise over {args.ms:g} ms: largest {rise.max():.2f} um, "
              f"at the end {rise[-1]:.2f} um")
    return 0


if __name__ == "__main__":
    sys.exit(main())
