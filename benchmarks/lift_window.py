"""How long must the boundaries' lift be averaged to equal the weight of a deposited bed?

    python benchmarks/lift_window.py [--steps 10000] [--seed 5]

Deposits the tests' 60-grain bed (``tests/conftest.py``'s ``BED``, the bed of
``tests/test_deposition.py``), then advances it one step at a time and sums the vertical
force of the floor, the side wall and the symmetry plane on the grains (the test's own
``boundary_lift``). Prints the lift averaged over the first 1, 2, 5, 10 and 20 ms against
the bed's weight. Run in two checkouts whose roundings differ (the bed's deposition then
differs) to see how much of a short average is the bed's residual oscillation.
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's tigrain
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--seed", type=int, default=5)
    a = p.parse_args()
    import numpy as np

    import test_deposition as td
    from conftest import bed_scene
    from tigrain.scene import G
    from tigrain.protocol.simulation import Simulation

    sim = Simulation(bed_scene(f"seed={a.seed}"))
    sim.deposit()
    dt = sim.scenes[0].solver.dt
    n = sim.scenes[0].grains.count
    weight = sim.states[0].grains["mass"].sum() * G
    lift = np.empty(a.steps)
    for k in range(a.steps):
        sim.step(1, dt)
        lift[k] = td.boundary_lift(sim.snapshot(0), n)
    for window in (1e-3, 2e-3, 5e-3, 1e-2, 2e-2):
        m = int(round(window / dt))
        if m <= a.steps:
            print(f"{window * 1e3:5.1f} ms ({m:6d} steps): mean lift / weight - 1 = "
                  f"{lift[:m].mean() / weight - 1:+.4%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
