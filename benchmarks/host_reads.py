"""What a host read of the engine's fields costs: ``Field.to_numpy`` against
``Engine.read`` (one serial copy), for one scene of a batch of S.

    python -m benchmarks.host_reads [--scenes 1 16] [--repeats 200]

A recorded run reads a frame's snapshot (eleven fields) ten times a cycle and the sample
buffer every frame; with a batch, ``to_numpy()[s]`` copies every scene to keep one. Prints
microseconds a read (the median of ``--repeats``), and checks the two give equal arrays.

Its numbers: docs/performance.md, 'Host reads and Taichi's advanced optimisations' (the
table) and 'Choices in force'.
"""

import argparse
import statistics
import sys
import time

import numpy as np

SNAPSHOT_FIELDS = ("grain_q", "grain_v", "contact_count", "contact_other", "contact_ft",
                   "sleeper_q", "time", "contact_point", "contact_fn", "contact_age",
                   "contact_depth")


def timed(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, nargs="+", default=[1, 16])
    p.add_argument("--repeats", type=int, default=200)
    a = p.parse_args()
    from tigrain.protocol.beds import settled_simulation

    print(f"{'scenes':>6} {'field':>14} {'to_numpy()[s] us':>17} {'read(name, s) us':>17}")
    for n in a.scenes:
        _, sim = settled_simulation("assets/scenes/partial.toml", [], n)
        sim.step(100, dt=1e-6)
        e, s = sim.engine, n - 1
        total_old = total_new = 0.0
        for name in SNAPSHOT_FIELDS + ("sample_buf",):
            fld = getattr(e, name)
            if not np.array_equal(fld.to_numpy()[s], e.read(name, s)):
                raise SystemExit(f"{name}: read differs from to_numpy")
            old = timed(lambda: fld.to_numpy()[s], a.repeats)
            new = timed(lambda: e.read(name, s), a.repeats)
            total_old, total_new = total_old + old, total_new + new
            print(f"{n:>6} {name:>14} {old:>17.0f} {new:>17.0f}")
        print(f"{n:>6} {'all twelve':>14} {total_old:>17.0f} {total_new:>17.0f}")
        print(f"{n:>6} {'snapshot()':>14} {'':>17} {timed(lambda: sim.snapshot(s), a.repeats):>17.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
