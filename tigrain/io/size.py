"""What a recording will weigh on disk, told before it is written.

The figures are the byte budget of the main job (``assets/scenes/partial.toml``: 175 grains,
1000 cycles, 10 frames and 100 samples a cycle) while it runs, before the compaction at its
end, measured with ``python -m benchmarks.recording_bytes RUN.rrd`` and given in
``docs/recording.md`` ("Where the bytes go"), each divided by what it scales with. The
contact openings depend on the regime (a bed that loses more contacts logs more); the
estimate takes the main job's rate per grain.
"""

from __future__ import annotations

__all__ = ["GRAIN_FRAME_BYTES", "DRAWN_GRAIN_FRAME_BYTES", "SAMPLE_BYTES", "CYCLE_BYTES",
           "OPENING_BYTES_PER_GRAIN_CYCLE", "RUN_BYTES", "FRAMING", "expected_bytes"]

#: A grain in one frame: its exact pose (``/grains/pose``), its share of the frame's contacts
#: (``/contacts/pairs``) and of the sleeper's height: (61.71 + 11.56 + 4.22) MB /
#: (1000 cycles x 10 frames x 175 grains).
GRAIN_FRAME_BYTES = 44.28
#: The drawn layers (``record.drawn = true``) a grain and a frame, the openings' points
#: counted in: (352.13 - 167.34) MB of the file / (1000 cycles x 10 frames x 175 grains).
DRAWN_GRAIN_FRAME_BYTES = 105.6
#: One sample of the series on ``time``: 30.79 MB / (1000 cycles x 100 samples).
SAMPLE_BYTES = 307.9
#: The series on ``cycle`` (``/cycles/**``), a cycle: 5.84 MB / 1000 cycles.
CYCLE_BYTES = 5840.0
#: The contact openings, a grain and a cycle: 45.68 MB / (1000 cycles x 175 grains).
OPENING_BYTES_PER_GRAIN_CYCLE = 261.0
#: Once a run: the set-up's series (``/setup/**``), the scene, properties, blueprint, log
#: and fields: 0.14 MB in a run of the quick scene (its set-up frames counted apart).
RUN_BYTES = 140e3
#: The file over the sum of its chunks (Rerun's framing): 167.34 MB / 159.98 MB.
FRAMING = 1.046


def expected_bytes(scene, cycles: int | None = None) -> int:
    """About how many bytes the recording of ``scene`` (for ``cycles`` load cycles; None:
    the scene's own) will hold while the run goes on; the set-up's frames included."""
    n = scene.grains.count
    cycles = scene.load.cycles if cycles is None else cycles
    rec = scene.record
    frame = n * (GRAIN_FRAME_BYTES + (DRAWN_GRAIN_FRAME_BYTES if rec.drawn else 0.0))
    per_cycle = (rec.frames_per_cycle * frame + rec.samples_per_cycle * SAMPLE_BYTES + CYCLE_BYTES
                 + (OPENING_BYTES_PER_GRAIN_CYCLE * n if rec.openings else 0.0))
    setup = rec.deposition_frames * frame + RUN_BYTES
    return int(FRAMING * (cycles * per_cycle + setup))
