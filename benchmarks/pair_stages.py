"""How many neighbour pairs of the settled bed reach each stage of the contact loop.

    python -m benchmarks.pair_stages [--steps 2000]

Advances the bench's settled bed of ``assets/scenes/partial.toml`` (``settled-175``) by
``--steps`` steps of 1e-6 s, then counts, in numpy over the engine's neighbour lists: the
listed pairs, those whose circumcircles overlap, those that the projection on the line of
centroids does not separate, and those whose outlines overlap (separating-axis gap <= 0);
prints the gaps of the pairs that pass every test but do not touch, and how many pairs the
stored pair gaps skip now (``Engine.pair_gap``).

Its numbers: docs/performance.md, 'Where a step's time goes' ("Most pairs need no
geometry").
"""

import argparse
import sys

import numpy as np


def sat_gap(P: np.ndarray, Q: np.ndarray) -> float:
    """Largest separation of two CCW convex polygons on the edge normals of both."""
    g = -np.inf
    for A, B in ((P, Q), (Q, P)):
        for m in range(len(A)):
            e = A[(m + 1) % len(A)] - A[m]
            n = np.array([e[1], -e[0]]) / np.linalg.norm(e)  # outward
            g = max(g, (B @ n).min() - (A @ n).max())
    return g


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    a = p.parse_args()
    from tigrain.protocol.beds import settled_simulation

    _, sim = settled_simulation("assets/scenes/partial.toml", [], 1)
    sim.step(a.steps, dt=1e-6)
    e = sim.engine
    q, rot = e.grain_q.to_numpy()[0], e.grain_rot.to_numpy()[0]
    r, move = e.grain_radius.to_numpy()[0], e.grain_move.to_numpy()[0]
    nbr, count, gap = e.nbr.to_numpy()[0], e.nbr_count.to_numpy()[0], e.nbr_gap.to_numpy()[0]
    listed = circle = axis = touch = skipped = 0
    apart = []
    for i in range(len(r)):
        for k in range(count[i]):
            j = nbr[i, k]
            listed += 1
            skipped += move[i] + move[j] < gap[i, k]
            d = q[j, :2] - q[i, :2]
            if d @ d >= (r[i] + r[j]) ** 2:
                continue
            circle += 1
            P, Q = rot[i] + q[i, :2], rot[j] + q[j, :2]
            if (P @ d).max() < (Q @ d).min():
                continue
            axis += 1
            g = sat_gap(P, Q)
            if g <= 0:
                touch += 1
            else:
                apart.append(g)
    n = len(r)
    print(f"listed pairs {listed} ({listed / n:.2f} a grain), circumcircles overlap {circle}, "
          f"not separated on the line of centroids {axis}, outlines overlap {touch}")
    if apart:
        print(f"{len(apart)} pairs pass both tests apart: gaps {1e6 * min(apart):.2f}-"
              f"{1e6 * max(apart):.0f} um")
    print(f"skipped by the pair gaps this step: {skipped} of {listed}; "
          f"contacts {int(e.contact_count.to_numpy()[0].sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
