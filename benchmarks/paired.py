"""Two checkouts timed side by side, each pinned to its own core, cores swapped each round.

    python -m benchmarks.paired OLD_CHECKOUT NEW_CHECKOUT [--rounds 4] [--steps 100000]
        [--set key=value ...] [--old-env NAME=VALUE ...] [--new-env NAME=VALUE ...]

With ``--recorded CYCLES`` each side instead makes a whole recorded run of the scene
(``tigrain run``'s path: deposition, static load, then CYCLES load cycles written to a
recording in a temporary folder) and reports the loading's steps per second: what the
recording's own work (frames, openings, maps, host reads) costs beside the steps.

The two sides may be one checkout run with other environment variables (``--new-env
TIGRAIN_TI_ADVANCED_OPT=1``: a Taichi setting against the default).

On a shared machine one process's speed moves by 1.5x between runs, so timing the two
versions one after the other needs many alternations to show a 10 % change. Run at the
same time, the two see the same other tenants, clock and memory traffic; swapping the
cores each round removes a core's own bias. Each side advances the settled bed of
``assets/scenes/partial.toml`` (the bench's cached ``settled-175``, deposited by each
checkout's own code when its cache key differs) for ``--steps`` steps of 1e-6 s after a
warm-up, and reports steps per second. Prints one line a round and the median of the
ratios NEW / OLD. Needs two cores and ``taskset``.

Each side is a child process started in its checkout's root (``python -c``, which puts
the working directory first on the import path; ``PYTHONPATH`` is left out), so it
imports that checkout's ``tigrain``; the timing loop is this file's on both sides (run
with ``runpy``), so an old checkout needs no copy of this script. A checkout from before
``tigrain.protocol.beds`` takes the settled bed from ``apps.bench``.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


#: a side's process: this file run as ``__main__`` in the checkout's root (first on the path)
CHILD = "import runpy, sys; runpy.run_path(sys.argv.pop(1), run_name='__main__')"


def child(steps: int, overrides: list[str]) -> None:
    """Time the settled bed in this process (the checkout in the working directory)."""
    try:
        from tigrain.protocol.beds import settled_simulation
    except ImportError:  # a checkout from before tigrain.protocol.beds
        from apps.bench import settled_simulation

    _, sim = settled_simulation("assets/scenes/partial.toml", overrides, 1)
    sim.step(2000, dt=1e-6)
    chunk = 10000
    t0 = time.perf_counter()
    for _ in range(max(steps // chunk, 1)):
        sim.step(chunk, dt=1e-6)
        sim.engine.event_count.fill(0)
    print(f"STEPS_PER_S {max(steps // chunk, 1) * chunk / (time.perf_counter() - t0):.1f}")


def child_recorded(cycles: int, overrides: list[str]) -> None:
    """A recorded run of partial.toml in this process; its loading's steps per second."""
    import math
    import tempfile

    from tigrain.run import run_scene
    from tigrain.scene import load_scene

    scene = load_scene("assets/scenes/partial.toml", overrides)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_scene(scene, Path(tmp) / "run.rrd", cycles=cycles, progress=False)
    spc = scene.record.samples_per_cycle
    steps = cycles * spc * max(1, math.ceil(scene.period / (spc * scene.solver.dt)))
    print(f"STEPS_PER_S {steps / result.wall_time['loading']:.1f}")


def run_side(checkout: Path, core: int, steps: int, overrides: list[str],
             extra_env: list[str] = (), recorded: int = 0):
    cmd = ["taskset", "-c", str(core), sys.executable, "-c", CHILD,
           str(Path(__file__).resolve()), "--child", "--steps", str(steps),
           "--recorded", str(recorded)] + [f"--set={o}" for o in overrides]
    env = dict(os.environ, TIGRAIN_THREADS="1")
    for name in ("PYTHONPATH", "PYTHONSAFEPATH"):  # the checkout (working directory) first
        env.pop(name, None)
    env.update(item.split("=", 1) for item in extra_env)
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
    p.add_argument("--old-env", action="append", default=[], metavar="NAME=VALUE",
                   help="an environment variable of the old side only (repeatable)")
    p.add_argument("--new-env", action="append", default=[], metavar="NAME=VALUE",
                   help="an environment variable of the new side only (repeatable)")
    p.add_argument("--recorded", type=int, default=0, metavar="CYCLES",
                   help="time the loading of a recorded run of CYCLES cycles instead")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    for item in a.old_env + a.new_env:
        if "=" not in item:
            p.error(f"{item!r}: an environment variable is given as NAME=VALUE")
    if a.child:
        if a.recorded:
            child_recorded(a.recorded, a.set)
        else:
            child(a.steps, a.set)
        return 0
    if a.old is None or a.new is None:
        p.error("give the old and the new checkout")
    ratios = []
    for r in range(a.rounds):
        core_old, core_new = (0, 1) if r % 2 == 0 else (1, 0)
        po = run_side(a.old.resolve(), core_old, a.steps, a.set, a.old_env, a.recorded)
        pn = run_side(a.new.resolve(), core_new, a.steps, a.set, a.new_env, a.recorded)
        old, new = rate(po), rate(pn)
        ratios.append(new / old)
        print(f"round {r + 1}: old {old:,.0f} steps/s (core {core_old}), new {new:,.0f} "
              f"steps/s (core {core_new}), new/old {new / old:.3f}", flush=True)
    print(f"median new/old over {a.rounds} rounds: {statistics.median(ratios):.3f} "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
