"""Where a recording's bytes go: each entity's chunks, as stored and uncompressed.

    python -m benchmarks.recording_bytes RUN.rrd [--columns N]
    python -m benchmarks.recording_bytes --run SCENE.toml [--set KEY=VALUE ...] [--columns N]

Every chunk of the recording is read back (Rerun's ``RrdReader``), written again as one Arrow
IPC stream (its uncompressed size) and compressed with LZ4 (about what the file stores:
Rerun compresses each message with LZ4). The entities are grouped as the recording
contract groups them (``docs/recording.md``): the drawn frames (``/world/**``, in a file
written with ``record.drawn``), the exact poses (``/grains/pose``), each frame's contacts
(``/contacts/pairs``), the contact openings, the scalar series on ``time`` and on
``cycle``, the set-up's series, the fields, and the rest (scene, properties, blueprint,
log). Per group: chunks, rows, bytes uncompressed and after LZ4, and its share of the
file, with the cycles the recording holds to give bytes per cycle. ``--columns N`` also
lists the N largest columns (a component of a drawn entity, of the poses or of a group, or
Rerun's own row ids and timelines), each written and compressed alone: what a change of
layout could save.

``--run SCENE.toml`` first records the scene (its overrides with ``--set``) into a
temporary folder with the rewrite at a completed run's end turned off for this process
(``tigrain.io.rrd.RrdFile.add_footer``), so that the file is measured as it stood while
the run went on, beside ``tigrain.io.size.expected_bytes`` of the scene; then rewrites a
copy as a completed run is rewritten (compacted, with the footer; its time and this
process's peak memory) and measures that too.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import pyarrow as pa
import rerun as rr

from tigrain.io.schema import PATH_FIELDS, PATH_OPENINGS, PATH_PAIRS, PATH_POSE


def group_of(entity: str) -> str:
    if entity.startswith("/world"):
        return "frames: drawn (/world/**)"
    if entity == PATH_POSE:
        return "frames: exact poses (/grains/pose)"
    if entity == PATH_PAIRS:
        return "frames: contacts (/contacts/pairs)"
    if entity == PATH_OPENINGS:
        return "contact openings"
    if entity.startswith("/cycles"):
        return "series on cycle (/cycles/**)"
    if entity.startswith("/setup"):
        return "set-up series (/setup/**)"
    if entity.startswith(PATH_FIELDS):
        return "fields (/fields/**)"
    if entity.startswith(("/sleeper", "/contacts", "/energy", "/grains")):
        return "series on time"
    return "scene, properties, blueprint, log"


def _sizes(batch, codec) -> tuple[int, int]:
    """(uncompressed, LZ4) bytes of a record batch written as one Arrow IPC stream."""
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, batch.schema) as w:
        w.write_batch(batch)
    buf = sink.getvalue()
    return buf.size, len(codec.compress(buf))


def budget(path: Path, columns: dict | None = None) -> tuple[dict, int]:
    """Per group: [chunks, rows, uncompressed bytes, LZ4 bytes]; and the cycles recorded.
    ``columns``, when given, gets ``{(group, column): [uncompressed, LZ4]}``."""
    codec = pa.Codec("lz4")
    out: dict[str, list[int]] = {}
    cycles = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = rr.chunk.RrdReader(path)
        for store in reader.recordings():
            for chunk in reader.stream(store=store):
                batch = chunk.to_record_batch()
                raw, lz4 = _sizes(batch, codec)
                name = group_of(chunk.entity_path)
                g = out.setdefault(name, [0, 0, 0, 0])
                g[0] += 1
                g[1] += batch.num_rows
                g[2] += raw
                g[3] += lz4
                part = chunk.entity_path if name.startswith("frames") else name
                for k, field in enumerate(batch.schema if columns is not None else []):
                    one = pa.RecordBatch.from_arrays([batch.column(k)], schema=pa.schema([field]))
                    c = columns.setdefault((part, field.name.split(":")[-1]), [0, 0])
                    for j, v in enumerate(_sizes(one, codec)):
                        c[j] += v
                if chunk.entity_path == "/cycles/settlement" and "cycle" in batch.schema.names:
                    cycles = max([cycles, *batch.column("cycle").to_pylist()])
    return out, cycles


def recorded_as_it_runs(scene_path: str, overrides: list[str], folder: Path) -> list[Path]:
    """Record the scene with the final rewrite off, then a rewritten copy: [as it ran, completed]."""
    import resource
    import shutil
    from unittest import mock

    from analysis.io import load_run
    from tigrain.io.rrd import RrdFile
    from tigrain.io.size import expected_bytes
    from tigrain.run import run_scene
    from tigrain.scene import load_scene

    scene = load_scene(scene_path, overrides)
    plain, completed = folder / "as-it-runs.rrd", folder / "completed.rrd"
    with mock.patch.object(RrdFile, "add_footer", return_value=False):
        run_scene(scene, plain, progress=False)
    expected = expected_bytes(scene)
    print(f"{scene_path}: {plain.stat().st_size / 1e6:.2f} MB while it ran; expected_bytes "
          f"{expected / 1e6:.2f} MB (the file is {plain.stat().st_size / expected:.3f} times it)")
    shutil.copyfile(plain, completed)
    run = load_run(completed)
    rewrite = RrdFile(completed, append_after=completed.stat().st_size)
    rewrite.size = completed.stat().st_size
    started = time.perf_counter()
    assert rewrite.add_footer(run.recording_id, int(run.properties["recording.start_time"]))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB -> GB (Linux)
    print(f"rewritten as a completed run is: {completed.stat().st_size / 1e6:.2f} MB in "
          f"{time.perf_counter() - started:.1f} s (peak memory of this process {peak:.2f} GB)\n")
    return [plain, completed]


def report(path: Path, columns: int) -> None:
    cols: dict | None = {} if columns > 0 else None
    groups, cycles = budget(path, cols)
    size = os.path.getsize(path)
    total = sum(g[3] for g in groups.values())
    print(f"{path}: {size / 1e6:.1f} MB, {cycles} cycles"
          + (f", {size / cycles / 1e3:.0f} kB a cycle" if cycles else ""))
    print("| part | chunks | rows | uncompressed MB | LZ4 MB | share of the LZ4 total |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, (n, rows, raw, lz4) in sorted(groups.items(), key=lambda kv: -kv[1][3]):
        print(f"| {name} | {n} | {rows} | {raw / 1e6:.2f} | {lz4 / 1e6:.2f} | "
              f"{100 * lz4 / total:.1f} % |")
    print(f"| all | {sum(g[0] for g in groups.values())} | {sum(g[1] for g in groups.values())} "
          f"| {sum(g[2] for g in groups.values()) / 1e6:.2f} | {total / 1e6:.2f} | "
          f"(the file: {size / 1e6:.2f} MB, Rerun's framing and schemas included) |")
    if cols:
        print(f"\nThe {columns} largest columns (each written and compressed alone):\n")
        print("| part | column | uncompressed MB | LZ4 MB | share of the LZ4 total |")
        print("| --- | --- | --- | --- | --- |")
        for (name, col), (raw, lz4) in sorted(cols.items(), key=lambda kv: -kv[1][1])[
                :columns]:
            print(f"| {name} | `{col}` | {raw / 1e6:.2f} | {lz4 / 1e6:.2f} | "
                  f"{100 * lz4 / total:.1f} % |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, nargs="?", help="a recording (.rrd)")
    p.add_argument("--run", dest="scene", metavar="SCENE.toml",
                   help="record this scene first, measured as it ran and completed")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scene override for --run (repeatable)")
    p.add_argument("--columns", type=int, default=0, metavar="N",
                   help="also list the N largest columns")
    args = p.parse_args(argv)
    if (args.run is None) == (args.scene is None):
        p.error("give a recording or --run SCENE.toml")
    if args.run is not None:
        report(args.run, args.columns)
        return 0
    with tempfile.TemporaryDirectory() as folder:
        for path in recorded_as_it_runs(args.scene, args.set, Path(folder)):
            report(path, args.columns)
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
