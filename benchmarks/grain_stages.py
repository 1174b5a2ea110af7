"""Time each launch of the grain-parallel schedule's step, on the scale case's tiled bed.

    python -m benchmarks.grain_stages --grains 11200 [--repeats 50]

The 175-grain bed deposited under gravity (``tigrain bench --case scale`` caches it) is
tiled ``N / 175`` times side by side, as in the bench's scale case, on the grain
schedule; after 100 steps every stage kernel is launched ``--repeats`` times on its own
and its mean time printed in microseconds, then a whole step of each schedule for
comparison (run with ``TIGRAIN_THREADS=1`` for one core). The neighbour stages do no
work unless a rebuild is due, so they show a launch's cost.

Its numbers: docs/performance.md, 'Two schedules' (the contact launch against a whole
scene-serial step).
"""

import argparse
import time

import numpy as np

STAGES = ("stage_predict", "stage_clear_cells", "stage_bin", "stage_list", "stage_contacts",
          "stage_correct", "stage_finish")


def main() -> None:
    import taichi as ti

    from tigrain.protocol.beds import settled_batch, settled_cache_path, tiled_bed
    from tigrain.scene import load_scene
    from tigrain.protocol.simulation import Simulation

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grains", type=int, default=11200)
    p.add_argument("--repeats", type=int, default=50)
    a = p.parse_args()
    plain = ["sleeper.enabled=false", "record.openings=false"]
    base = load_scene("assets/scenes/partial.toml", plain)
    path = settled_cache_path(base)
    if not path.exists():
        settled_batch([base])
    copies = a.grains // base.grains.count
    shapes, pos, ang, width = tiled_bed(path, copies)
    sims = {}
    for schedule in ("grain", "scene"):
        sc = load_scene("assets/scenes/partial.toml", [
            *plain, f"grains.count={copies * base.grains.count}",
            f"container.width={width * copies!r}", f"solver.schedule={schedule}"])
        sim = Simulation(sc, shapes=[shapes])
        sim.set_state(0, pos=pos, angle=ang)
        sim.step(100, dt=1e-6)
        sims[schedule] = sim
    e = sims["grain"].engine
    e.set_sample_steps(np.array([2 ** 30], dtype=np.int32))
    total = 0.0
    for name in STAGES:
        kernel = getattr(e, name)
        args = (0,) if name == "stage_predict" else ()
        ti.sync()
        t0 = time.perf_counter()
        for _ in range(a.repeats):
            kernel(*args)
        ti.sync()
        us = (time.perf_counter() - t0) / a.repeats * 1e6
        total += us
        print(f"{name:18s} {us:10.0f} us")
    print(f"{'sum of stages':18s} {total:10.0f} us")
    for schedule, sim in sims.items():
        t0 = time.perf_counter()
        sim.step(a.repeats, dt=1e-6)
        print(f"{schedule + ' step':18s} {(time.perf_counter() - t0) / a.repeats * 1e6:10.0f} us")


if __name__ == "__main__":
    main()
