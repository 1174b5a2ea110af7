"""Do two recordings of the same scene hold the same physics, to the bit?

    python -m benchmarks.same_recording A.rrd B.rrd [--frames]

Two runs of one scene never give byte-identical files (recording ids, wall times), but
a change that keeps the engine's arithmetic must give the same values. Compares, exactly,
the sampled series (settlement, force, acceleration, contact counts, permanent contacts),
the per-cycle series and the contact openings; ``--frames`` adds the grain frames
(positions and angles: large). Prints one line a series and exits 1 if any differs.
"""

import argparse
import sys

import numpy as np

SERIES = ("settlement", "force", "acceleration", "contact_count", "permanent_contacts",
          "cycle_settlement", "cycle_permanent_contacts", "cycle_peak_acceleration")


def same(a, b) -> bool:
    a, b = (x if isinstance(x, tuple) else (x,) for x in (a, b))
    return len(a) == len(b) and all(np.array_equal(np.asarray(x), np.asarray(y))
                                    for x, y in zip(a, b))


def value(run, name: str):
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
    names = list(SERIES) + ["openings"] + (["grain_frames"] if args.frames else [])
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
