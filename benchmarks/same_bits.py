"""Does a change keep the scene-serial schedule's results to the bit? Run this script with
the checkout before and after the change, from the same settled checkpoint, and compare.

    python -m benchmarks.same_bits before.npz CHECKPOINT     # in the old checkout's root
    python -m benchmarks.same_bits after.npz CHECKPOINT      # in the new one's
    python -m benchmarks.same_bits --compare before.npz after.npz

CHECKPOINT is a settled bed of ``assets/scenes/partial.toml`` (``tigrain bench`` caches
one in ``$TIGRAIN_CACHE``, default ``~/.cache/tigrain/settled-partial-*.npz``). Four runs
are stored: the bed under a 30 Hz, 1 kN load for 20,000 steps of 1e-6 s with openings (the
full contact law), 60 grains deposited by the Gear scheme with energy bookkeeping for
20,000 steps, the tests' 60-grain bed (``tests/conftest.py``'s ``BED``, copied here as
``BED``: no sleeper, no openings, velocity Verlet at the default step) deposited for
40,000 steps, and a batch of two such beds (other seeds) advanced together for 20,000
steps. A layout compiles to its own machine code, and under Taichi's fast math (which lets
LLVM reassociate sums) a change can keep one layout's bits and not another's: the
sleeper-less bed is here because it once differed where the other two did not. With
``TIGRAIN_TI_FAST_MATH=0`` on both sides the check tells whether a change is exact (the
same arithmetic); without it, whether the default build keeps its bits
(``docs/performance.md``, "Same bits, and fast math"). ``--compare`` prints, for each
array, whether the two files hold the same bits, and exits 1 if any differs.

Run it as ``python -m benchmarks.same_bits`` from the root of the checkout under test:
``-m`` puts the working directory first on the import path, so the script imports that
checkout's ``tigrain``, not the one the environment has installed (an editable install
points at one checkout: from another, the script would compare that one with itself); the
line it prints names the ``tigrain`` it used. In an old checkout copy this file into its
``benchmarks/`` (no ``__init__.py`` is needed there) and leave ``PYTHONPATH`` unset. It
imports nothing from ``tests/`` and tries the new module paths before the old ones.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

#: the tests' 60-grain bed: ``tests/conftest.py``'s ``BED`` (compile-time keys), copied
BED = ("grains.count=60", "sleeper.enabled=false", "record.openings=false")


def bed_scene(*overrides: str):
    """``tests/conftest.py``'s ``bed_scene``: the 60-grain bed of default 5 mm grains
    without sleeper, run-time values from ``overrides``."""
    from tigrain.scene import load_scene

    return load_scene(None, [*BED, *overrides])


def record(out: str, checkpoint: str) -> None:
    import tigrain
    from tigrain.engine import Engine
    from tigrain.scene import load_scene
    try:
        from tigrain.protocol.simulation import Simulation
    except ImportError:  # a checkout from before the protocol package
        from tigrain.simulation import Simulation

    res = {}
    sim = Simulation(load_scene("assets/scenes/partial.toml"))
    sim.load_checkpoint(checkpoint)
    sim.params[0, Engine.P_DF] = 1000.0
    sim.params[0, Engine.P_OMEGA] = 2 * np.pi * 30.0
    sim.params[0, Engine.P_LOAD_ON] = 1.0
    sim.params[0, Engine.P_EVENTS_ON] = 1.0
    for _ in range(4):
        sim.step(5000, dt=1e-6)
    res["loaded_q"] = sim.engine.grain_q.to_numpy()
    res["loaded_sleeper"] = sim.engine.sleeper_q.to_numpy()
    res["loaded_openings"] = sim.engine.event_count.to_numpy()
    gear = Simulation(load_scene("assets/scenes/partial.toml", [
        "solver.integrator=gear", "record.energy=true", "grains.count=60"]))
    for _ in range(4):
        gear.step(5000)
    res["gear_q"] = gear.engine.grain_q.to_numpy()
    res["gear_energy"] = gear.engine.energy_acc.to_numpy()
    bed = Simulation(bed_scene("seed=5"))
    for _ in range(8):
        bed.step(5000)
    res["bed_q"] = bed.engine.grain_q.to_numpy()
    batch = Simulation([bed_scene("seed=6"), bed_scene("seed=7")])  # two scenes, one launch
    for _ in range(4):
        batch.step(5000)
    res["batch_q"] = batch.engine.grain_q.to_numpy()
    np.savez(out, **res)
    print(f"wrote {out} (tigrain from {Path(tigrain.__file__).parent}): {', '.join(res)}")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    same = True
    for k in a.files:
        eq = k in b.files and np.array_equal(a[k], b[k])
        same &= eq
        print(f"{k:16s} {'same bits' if eq else 'DIFFERENT'}")
    return 0 if same else 1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--compare", action="store_true", help="compare two files written before")
    p.add_argument("first")
    p.add_argument("second")
    a = p.parse_args()
    if a.compare:
        return compare(a.first, a.second)
    record(a.first, a.second)
    return 0


if __name__ == "__main__":
    sys.exit(main())
