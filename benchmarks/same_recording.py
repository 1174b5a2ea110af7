"""Do two recordings of the same scene hold the same physics, to the bit?

    python -m benchmarks.same_recording A.rrd B.rrd [--frames]

Two runs of one scene never give byte-identical files (recording ids, wall times), but
a change that keeps the engine's arithmetic must give the same values. Compares, exactly,
the sampled series (settlement, force, acceleration, contact counts, permanent contacts),
the per-cycle series and the contact openings; ``--frames`` adds what the frames hold
(large): the grain frames (positions and angles), the colouring values, the contacts per
grain, the sleeper's height, the drawn outlines, the contact network and the maps. The
two files may be of different schema versions: a recording of schema 3 holds each
frame's contacts and draws its outlines and network from the exact data, one of schema 2
held them drawn (float32), so the network is compared at float32 precision. Prints one
line a series and exits 1 if any differs.
"""

import argparse
import sys

import numpy as np

SERIES = ("settlement", "force", "acceleration", "contact_count", "permanent_contacts",
          "cycle_settlement", "cycle_permanent_contacts", "cycle_peak_acceleration")
FRAMES = ("grain_frames", "grain_values", "grain_contact_counts", "sleeper_frames",
          "drawn_outlines", "contact_network", "maps")


def same(a, b) -> bool:
    a, b = (x if isinstance(x, tuple) else (x,) for x in (a, b))
    return len(a) == len(b) and all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
                                    for x, y in zip(a, b))


def value(run, name: str):
    if name == "grain_values":  # absent before the load: compared as NaN there
        values = run.pose_component("value")
        n = len(run.grain_shapes()[1])
        return (np.stack([np.full(n, np.nan) if v is None else v for v in values]),)
    if name == "drawn_outlines":
        t, frames = run.drawn_grain_outlines()
        return t, np.concatenate([np.concatenate(f) for f in frames if f] or [np.zeros((0, 2))])
    if name == "contact_network":
        t, segments = run.contact_frames()
        flat = np.concatenate([s.reshape(-1, 4) for s in segments] or [np.zeros((0, 4))])
        return t, np.array([len(s) for s in segments]), flat.astype(np.float32)
    if name == "maps":
        fields = run.fields()
        return tuple(fields[k].values for k in sorted(fields))
    v = getattr(run, name)
    return v() if callable(v) else v


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--frames", action="store_true", help="compare the grain frames too")
    args = p.parse_args()
    from analysis.io import load_run

    ra, rb = load_run(args.a), load_run(args.b)
    names = list(SERIES) + ["openings"] + (list(FRAMES) if args.frames else [])
    ok = True
    for name in names:
        va = value(ra, name)
        eq = same(va, value(rb, name))
        ok &= eq
        n = len(va[0])
        print(f"{name:26s} {'same bits' if eq else 'DIFFERENT'} ({n} values)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
