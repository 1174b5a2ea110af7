"""A custom observer: count where contacts open during the load, and follow the sleeper.

    python examples/observer.py [CYCLES]

A :class:`~tigrain.protocol.observers.Observer` receives what the simulation measures:
phases, frames (numpy snapshots), samples, cycle values, contact openings, progress.
Implement the methods you need; the recorder of ``tigrain run`` is one such observer.
"""

import sys

import numpy as np

from tigrain.protocol.observers import Observer
from tigrain.protocol.simulation import Simulation
from tigrain.scene import load_scene


class Openings(Observer):
    """Openings of grain-grain contacts in bins across the container's width, and the
    sleeper's lowest point per cycle."""

    def __init__(self, width: float, bins: int = 5):
        self.edges = np.linspace(0.0, width, bins + 1)
        self.counts = np.zeros(bins, dtype=int)
        self.n_grains = None
        self.lowest: list[float] = []

    def on_phase(self, s, phase, info):
        print(f"[{phase}] " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                        for k, v in info.items()))

    def on_frame(self, s, timeline, t, snap):
        self.n_grains = len(snap.pos)

    def on_openings(self, s, t, pos, pairs):
        grains = pairs[:, 1] < self.n_grains  # boundary ids are N + k
        self.counts += np.histogram(pos[grains, 0], self.edges)[0]

    def on_samples(self, s, timeline, samples):
        if timeline == "time":
            self.lowest.append(float(samples["sleeper_y"].min()))


def main(cycles: int = 3) -> Openings:
    scene = load_scene("assets/scenes/quick.toml", [f"load.cycles={cycles}"])
    obs = Openings(scene.container.width)
    sim = Simulation(scene, observer=obs)
    sim.setup()
    sim.load_cycles()
    for lo, hi, n in zip(obs.edges[:-1], obs.edges[1:], obs.counts):
        print(f"x in [{lo * 1e3:4.1f}, {hi * 1e3:4.1f}] mm: {n} openings")
    print(f"the sleeper's lowest bottom: {min(obs.lowest) * 1e3:.3f} mm above the floor")
    return obs


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
