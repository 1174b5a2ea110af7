"""A batch: several scenes on one compiled engine, advanced together.

    python examples/batch.py [CYCLES]

Scenes that differ only in run-time keys (the load's amplitude, frequency and form here;
``docs/scene-keys.md`` marks the compile-time ones) share one compilation and run as the
scenes of one batch; each scene's results are those it would give alone (to the bit,
``tests/test_batch.py``).
"""

import sys

from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation
from tigrain.scene import load_scene

LOADS = [("haversine", 100.0, 20.0), ("haversine", 100.0, 40.0), ("sine", 100.0, 40.0)]


def main(cycles: int = 3) -> list[dict]:
    scenes = [load_scene("assets/scenes/quick.toml",
                         [f"load.form={form}", f"load.dF={dF}", f"load.frequency={f}",
                          f"load.cycles={cycles}", f"name=quick_{form}_f{f:g}"])
              for form, dF, f in LOADS]
    log = SampleLog(len(scenes))
    sim = Simulation(scenes, observer=log)
    sim.setup()  # each scene deposits its own bed (the same seed: the same bed)
    sim.load_cycles()
    out = []
    for s, sc in enumerate(scenes):
        c = log.cycles(s)
        out.append(c)
        print(f"{sc.name}: settlement after {cycles} cycles {c['settlement'][-1] * 1e3:.4f} mm, "
              f"median acceleration {sorted(c['acceleration_amplitude'])[len(c['n']) // 2]:.3f} g")
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
