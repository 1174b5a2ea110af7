"""Are the drawn layers made afterwards those a run draws live, to the bit?

    python -m benchmarks.drawn_layers RUN.rrd LIVE.rrd

``RUN.rrd`` is a recording without its drawn layers (``record.drawn = false``, the
default), ``LIVE.rrd`` one of the same scene written with ``record.drawn = true``. Draws
RUN's layers as ``tigrain view`` does (:func:`apps.view.write_drawn`, into a temporary
file) and compares every drawn component (``/world/**`` but the walls: outlines, contact
network, sleeper box, openings' points) with LIVE's, row by row in time order; LIVE's exact
sleeper height, which RUN holds itself, is left out. Prints one line a component, the
time and memory the drawing took, and exits 1 if any differs.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr

EXACT = {("/world/sleeper", "y")}


def drawn_components(path: Path) -> dict[tuple[str, str], pa.Table]:
    """(entity, component) -> table of (time ns, value), sorted by time, rows without the
    component left out."""
    parts: dict[tuple[str, str], list[pa.Table]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = rr.chunk.RrdReader(path)
        for store in reader.recordings():
            for chunk in reader.stream(store=store):
                if chunk.is_static or not chunk.entity_path.startswith("/world/"):
                    continue
                batch = chunk.to_record_batch()
                t = batch.column("time").cast(pa.int64())
                for f in batch.schema:
                    if (f.metadata or {}).get(b"rerun:kind") != b"data":
                        continue
                    col = batch.column(f.name)
                    rows = pa.table({"time": t, "value": col}).filter(pc.invert(pc.is_null(col)))
                    parts.setdefault((chunk.entity_path, f.name), []).append(rows)
    out = {}
    for key, tables in parts.items():
        table = pa.concat_tables(tables).combine_chunks()
        out[key] = table.take(pc.sort_indices(table, sort_keys=[("time", "ascending")]))
    return out


def differences(drawn: Path, live: Path) -> list[str]:
    """What differs between the drawn layers of ``drawn`` (drawn afterwards) and of ``live``
    (a run written with ``record.drawn``), one line each; empty: the same bits. A component
    with no rows counts as a difference."""
    made = drawn_components(drawn)
    kept = {k: v for k, v in drawn_components(live).items() if k not in EXACT}
    out = [f"{k[0]} {k[1]}: only drawn afterwards" for k in sorted(set(made) - set(kept))]
    out += [f"{k[0]} {k[1]}: only live" for k in sorted(set(kept) - set(made))]
    out += [f"{k[0]} {k[1]}: DIFFERENT" for k in sorted(set(made) & set(kept))
            if not len(made[k]) or not made[k].equals(kept[k])]
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a recording without drawn layers")
    p.add_argument("live", type=Path, help="the same scene recorded with record.drawn = true")
    args = p.parse_args()
    from apps.view import write_drawn

    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        drawn = write_drawn(args.run, Path(folder) / "run.drawn.rrd", progress=False)
        took, size = time.perf_counter() - started, drawn.stat().st_size
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB -> GB (Linux)
        print(f"drawn in {took:.1f} s, {size / 1e6:.1f} MB, peak memory {peak:.2f} GB")
        for (entity, name), table in sorted(drawn_components(drawn).items()):
            print(f"{entity:18s} {name:26s} {len(table)} rows")
        found = differences(drawn, args.live)
    print("\n".join(found) if found else "every drawn component: the same bits as the live run's")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
