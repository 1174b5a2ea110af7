"""What a recording will weigh on disk, told before it is written.

The figures are the byte budget of the main job (``assets/scenes/partial.toml``: 175 grains,
1000 cycles, 10 frames and 100 samples a cycle), measured with ``python -m
benchmarks.recording_bytes RUN.rrd`` and given in ``docs/recording.md`` ("Where the bytes
go"), each divided by what it scales with. The contact openings depend on the regime (a
bed that loses more contacts logs more); the estimate takes the main job's rate per grain.
The nine 1000-cycle runs of Table 1 write 0.92 to 1.22 times the estimate; a short run of
the 40-grain quick scene (6 cycles) 1.7 to 1.8 times it (Rerun's framing of many small
chunks, and more openings a grain).
"""

from __future__ import annotations

__all__ = ["GRAIN_FRAME_BYTES", "SAMPLE_BYTES", "CYCLE_BYTES", "OPENING_BYTES_PER_GRAIN_CYCLE",
           "RUN_BYTES", "FRAMING", "expected_bytes"]

#: A grain in one frame: its drawn outline (``/world/**``) and exact pose (``/grains/pose``):
#: (149.0 + 69.3) MB / (1000 cycles x 10 frames x 175 grains).
GRAIN_FRAME_BYTES = 124.7
#: One sample of the series on ``time``: 29.5 MB / (1000 cycles x 100 samples).
SAMPLE_BYTES = 295.0
#: The series on ``cycle`` (``/cycles/**``), a cycle: 5.2 MB / 1000 cycles.
CYCLE_BYTES = 5200.0
#: The contact openings, a grain and a cycle: 61.0 MB / (1000 cycles x 175 grains).
OPENING_BYTES_PER_GRAIN_CYCLE = 348.6
#: Once a run: the set-up's series (``/setup/**``), the scene, properties, blueprint, log
#: and fields: 0.14 MB in a run of the quick scene (its set-up frames counted apart).
RUN_BYTES = 140e3
#: The file over the sum of its chunks (Rerun's framing, the footer): 323 MB / 314.2 MB.
FRAMING = 1.028


def expected_bytes(scene, cycles: int | None = None) -> int:
    """About how many bytes the recording of ``scene`` (for ``cycles`` load cycles; None:
    the scene's own) will hold; the set-up's frames included."""
    n = scene.grains.count
    cycles = scene.load.cycles if cycles is None else cycles
    rec = scene.record
    per_cycle = (rec.frames_per_cycle * n * GRAIN_FRAME_BYTES
                 + rec.samples_per_cycle * SAMPLE_BYTES + CYCLE_BYTES
                 + (OPENING_BYTES_PER_GRAIN_CYCLE * n if rec.openings else 0.0))
    setup = rec.deposition_frames * n * GRAIN_FRAME_BYTES + RUN_BYTES
    return int(FRAMING * (cycles * per_cycle + setup))
