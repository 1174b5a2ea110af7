"""Cost of one polygon-polygon overlap, and of inlining it at more than one call site.

    python -m benchmarks.overlap [--pairs 400] [--repeats 500]

Pairs of random six-vertex grains (r = 5 mm) touching along a random direction: two in
three overlap by 1 um, one in three are 0.1 mm apart (neighbours that do not touch). One
serial loop over the pairs, repeated; ``sites`` is how many copies of the inlined overlap
the loop body holds (1: one call; 2: the same call on alternating branches, as an engine
with a grain and a sleeper call site would have). Prints ns a pair, median of 5 timings
(min beside it). Run from a checkout's root it imports that checkout's ``tigrain`` (so that
two checkouts can be compared with one installed environment).

Its numbers: docs/performance.md, 'Two checkouts side by side' (the machine's gauge) and
'Measured and not kept' (the clip's branch as selects).
"""

import argparse
import statistics
import time

import numpy as np
import taichi as ti

from tigrain import runtime
from tigrain.physics.geometry import overlap_polygon_polygon


REACH2 = 2 * 5e-3 ** 2  # the two grains' squared circumradii (r = 5 mm): the screen's scale


def grain(rng, r):
    th = np.linspace(0.0, 2.0 * np.pi, 7)[:6] + rng.uniform(-0.3, 0.3, 6)
    rr = r * rng.uniform(0.7, 1.0, 6)
    return np.stack([rr * np.cos(th), rr * np.sin(th)], 1)


def separated(p, q):
    for a, b in ((p, q), (q, p)):
        for k in range(len(a)):
            e = a[(k + 1) % len(a)] - a[k]
            n = np.array([e[1], -e[0]])  # outward for CCW
            if np.all((b - a[k]) @ n > 0.0):
                return True
    return False


def pairs(n, seed=1):
    """(P, Q, cq): Q relative to P's centroid, just touching along a random direction."""
    rng = np.random.default_rng(seed)
    P = np.zeros((n, 6, 2))
    Q = np.zeros((n, 6, 2))
    cq = np.zeros((n, 2))
    for b in range(n):
        p, q = grain(rng, 5e-3), grain(rng, 5e-3)
        ang = rng.uniform(0.0, 2.0 * np.pi)
        u = np.array([np.cos(ang), np.sin(ang)])
        lo, hi = 0.0, 2e-2  # bisection on the distance at which they touch
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if separated(p, q + mid * u) else (mid, hi)
        d = lo - (1e-6 if b % 3 else -1e-4)
        P[b], Q[b], cq[b] = p, q + d * u, d * u
    return P, Q, cq


def make_kernel(sites):
    @ti.kernel
    def run(P: ti.types.ndarray(), Q: ti.types.ndarray(), cq: ti.types.ndarray(),
            reps: ti.i32, out: ti.types.ndarray()):
        ti.loop_config(serialize=True)
        for _ in range(1):
            acc = 0.0
            for rep in range(reps):
                for b in range(P.shape[0]):
                    Pm = ti.Matrix.zero(float, 6, 2)
                    Qm = ti.Matrix.zero(float, 6, 2)
                    for v in ti.static(range(6)):
                        Pm[v, 0] = P[b, v, 0]
                        Pm[v, 1] = P[b, v, 1]
                        Qm[v, 0] = Q[b, v, 0]
                        Qm[v, 1] = Q[b, v, 1]
                    c = ti.math.vec2(cq[b, 0], cq[b, 1])
                    if ti.static(sites == 1) or b % 2 == 0:
                        a, n, o, g, seg, depth = overlap_polygon_polygon(Pm, Qm, c, REACH2)
                        acc += a + n[0] + o[0] + g[0] + seg + depth
                    else:
                        a, n, o, g, seg, depth = overlap_polygon_polygon(Pm, Qm, c, REACH2)
                        acc += a + n[0] + o[0] + g[0] + seg + depth
            out[0] = acc
    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=500)
    a = ap.parse_args()
    runtime.init(threads=1)
    P, Q, cq = pairs(a.pairs)
    out = np.zeros(1)
    for sites in (1, 2):
        k = make_kernel(sites)
        k(P, Q, cq, 1, out)  # compile
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            k(P, Q, cq, a.repeats, out)
            ts.append((time.perf_counter() - t0) / (a.repeats * a.pairs) * 1e9)
        print(f"sites {sites}: {statistics.median(ts):.1f} ns a pair (min {min(ts):.1f}), "
              f"checksum {out[0]:.9e}")


if __name__ == "__main__":
    main()
