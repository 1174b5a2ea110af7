"""A Simulation without a recorder: set up the quick bed and load it, reading the cycles.

    python examples/simulation.py [CYCLES]

The library's smallest use: a scene from a file, the set-up (deposition, the sleeper
placed, the static load) and a few load cycles, with :class:`SampleLog` keeping what the
simulation measures in memory. Nothing is written to disk.
"""

import sys

from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation
from tigrain.scene import load_scene


def main(cycles: int = 3) -> dict:
    scene = load_scene("assets/scenes/quick.toml", [f"load.cycles={cycles}"])
    log = SampleLog()  # one scene, samples of the "time" (loading) timeline
    sim = Simulation(scene, observer=log)
    sim.setup()
    bed = sim.bed_state(0)
    print(f"bed: {bed['bed_height'] * 1e3:.1f} mm high, solid fraction "
          f"{bed['solid_fraction']:.3f}, {bed['contacts']} contacts")
    sim.load_cycles()
    cycles_ = log.cycles(0)
    for n, h, a in zip(cycles_["n"], cycles_["settlement"], cycles_["acceleration_amplitude"]):
        print(f"cycle {int(n)}: settlement {h * 1e3:.4f} mm, acceleration {a:.3f} g at the "
              "load frequency")
    return cycles_


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
