"""Two checkouts timed side by side, each pinned to its own core, cores swapped each round.

    python benchmarks/paired.py OLD_CHECKOUT NEW_CHECKOUT [--rounds 4] [--steps 100000]
        [--set key=value ...]

On a shared machine one process's speed moves by 1.5x between runs, so timing the two
versions one after the other needs many alternations to show a 10 % change. Run at the
same time, the two see the same other tenants, clock and memory traffic; swapping the
cores each round removes a core's own bias. Each side advances the settled bed of
``assets/scenes/partial.toml`` (the bench's cached ``settled-175``, deposited by each
checkout's own code when its cache key differs) for ``--steps`` steps of 1e-6 s after a
warm-up, and reports steps per second. Prints one line a round and the median of the
ratios NEW / OLD. Needs two cores and ``taskset``.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def child(steps: int, overrides: list[str]) -> None:
    """Time the settled bed in this process (the checkout on sys.path)."""
    sys.path.insert(0, os.getcwd())
    from apps.bench import settled_simulation

    _, sim = settled_simulation("assets/scenes/partial.toml", overrides, 1)
    sim.step(2000, dt=1e-6)
    chunk = 10000
    t0 = time.perf_counter()
    for _ in range(max(steps // chunk, 1)):
        sim.step(chunk, dt=1e-6)
        sim.engine.event_count.fill(0)
    print(f"STEPS_PER_S {max(steps // chunk, 1) * chunk / (time.perf_counter() - t0):.1f}")


def run_side(checkout: Path, core: int, steps: int, overrides: list[str]):
    cmd = ["taskset", "-c", str(core), sys.executable, str(Path(__file__).resolve()),
           "--child", "--steps", str(steps)] + [f"--set={o}" for o in overrides]
    env = dict(os.environ, PYTHONPATH=str(checkout), TIGRAIN_THREADS="1")
    return subprocess.Popen(cmd, cwd=checkout, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)


def rate(proc) -> float:
    out, _ = proc.communicate()
    for line in out.splitlines():
        if line.startswith("STEPS_PER_S"):
            return float(line.split()[1])
    raise RuntimeError(f"no timing in the output (exit {proc.returncode}): {out[-500:]}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", nargs="?", type=Path)
    p.add_argument("new", nargs="?", type=Path)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--steps", type=int, default=100000)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        child(a.steps, a.set)
        return 0
    if a.old is None or a.new is None:
        p.error("give the old and the new checkout")
    ratios = []
    for r in range(a.rounds):
        core_old, core_new = (0, 1) if r % 2 == 0 else (1, 0)
        po = run_side(a.old.resolve(), core_old, a.steps, a.set)
        pn = run_side(a.new.resolve(), core_new, a.steps, a.set)
        old, new = rate(po), rate(pn)
        ratios.append(new / old)
        print(f"round {r + 1}: old {old:,.0f} steps/s (core {core_old}), new {new:,.0f} "
              f"steps/s (core {core_new}), new/old {new / old:.3f}", flush=True)
    print(f"median new/old over {a.rounds} rounds: {statistics.median(ratios):.3f} "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
