"""One run end to end: scene -> simulation -> recording, with progress and a summary.

:class:`RecordingObserver` turns what the simulation measures into the recording contract
(``docs/recording.md``): scalars are buffered and written in columns, geometry at the
frame rate, openings as events. Phases before the load (deposition, static load) are
written on the ``time`` timeline at negative times (``t - t_load_start``), once their
length is known; an interrupted set-up still writes what it buffered.

Checkpoints and resume: every ``record.checkpoint_cycles`` load cycles the recording is
flushed and the state saved beside it (``OUT.rrd`` -> ``OUT.ckpt.npz``, written atomically),
with the length of the recording at that flush and what the recorder needs to go on.
:func:`resume_run` cuts the recording back to that length, which drops whatever was written
after the checkpoint, and appends the rest of the run to it with the same recording id: one
recording whose data equal those of an uninterrupted run. A completed run removes its
checkpoint.
"""

from __future__ import annotations

import hashlib
import math
import sys
import time as wallclock
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, runtime
from .engine.energy import CHANNELS as BALANCE_CHANNELS
from .engine.energy import balance_error
from .errors import RecordingError, TigrainError
from .io.fields import MapGrid, contact_counts, default_cell
from .io.provenance import process_entry, provenance, with_history
from .io.schema import CYCLE_PATHS, ENERGY_PATHS, SAMPLE_PATHS, SCHEMA_VERSION, SETUP_PATHS
from .protocol.checkpoint import read_extra
from .protocol.observers import Fanout, Observer, Snapshot
from .protocol.simulation import Simulation
from .scene import Scene, scene_from_dict, scene_to_flat, scene_to_toml


class _Columns:
    """Growing columns of float64 values, emptied on demand."""

    def __init__(self):
        self.t: list[np.ndarray] = []
        self.cols: dict[str, list[np.ndarray]] = {}

    def add(self, t, values: dict):
        self.t.append(np.atleast_1d(np.asarray(t, dtype=np.float64)))
        for k, v in values.items():
            self.cols.setdefault(k, []).append(np.atleast_1d(np.asarray(v, dtype=np.float64)))

    def peek(self):
        if not self.t:
            return None, {}
        return np.concatenate(self.t), {k: np.concatenate(v) for k, v in self.cols.items()}

    def take(self):
        t, cols = self.peek()
        self.t, self.cols = [], {}
        return t, cols

    def __len__(self):
        return sum(len(x) for x in self.t)


class RecordingObserver(Observer):
    """Writes one scene of a Simulation into a :class:`tigrain.io.recorder.Recorder`."""

    def __init__(self, recorder, sim: Simulation, s: int = 0, buffer_samples: int = 2000):
        self.rec = recorder
        self.sim = sim
        self.s = s
        self.buffer_samples = buffer_samples
        self.flush_interval_s = 1.0  # wall clock: what a kill can lose
        self.last_flush = wallclock.monotonic()
        self.samples = _Columns()
        self.cycles = _Columns()
        self.setup_samples = _Columns()
        self.setup_frames: list[tuple[float, Snapshot]] = []
        self.pos_start: np.ndarray | None = None
        self.n = sim.layout.n_grains
        self.energy = sim.layout.energy
        self.energy_ref: dict | None = None  # the first loading sample: the balance's origin
        st = sim.states[s]
        sc = st.scene
        self.fields_start = sc.record.fields_start if sc.record.fields else None
        self.frequency = sc.load.frequency
        self.grid = None  # MapGrid of the loading frames, made at the start of loading
        body = st.grains["vertices"]
        recorder.log_geometry_static(
            body, np.full(self.n, body.shape[1]), sc.container.width, sc.container.height,
            sleeper_width=sc.sleeper_width if sc.sleeper.enabled else None,
            sleeper_height=sc.sleeper.height if sc.sleeper.enabled else None)

    # -- simulation callbacks ---------------------------------------------------------
    def on_phase(self, s, phase, info):
        if s != self.s:
            return
        if phase == "loading":
            self.flush_setup()
            self.pos_start = self.sim.snapshot(s).pos
        if phase == "loading" and self.fields_start is not None:
            self.grid = self._map_grid()  # a resumed run restores its own (restore_arrays)
        # "loading resumed": pos_start comes with the checkpoint (see _run)
        self.rec.log_text(f"{phase}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in info.items()))

    def on_samples(self, s, timeline, samples):
        if s != self.s:
            return
        if timeline == "setup_time":
            self.setup_samples.add(samples["time"], {k: samples[k] for k in
                                                     ("kinetic", "v_max", "contacts",
                                                      "boundary_contacts", "depth_max",
                                                      "sleeper_y")})
            return
        cols = {k: samples[k] for k in SAMPLE_PATHS}
        if self.energy:
            if self.energy_ref is None:
                self.energy_ref = {k: float(samples[k][0]) for k in BALANCE_CHANNELS}
            samples = dict(samples, balance_error=balance_error(samples, self.energy_ref))
            cols.update({k: samples[k] for k in ENERGY_PATHS})
        self.samples.add(samples["time"], cols)
        if (len(self.samples) >= self.buffer_samples
                or wallclock.monotonic() - self.last_flush > self.flush_interval_s):
            self.flush_series()

    def on_cycles(self, s, n, values):
        if s != self.s:
            return
        self.cycles.add(n, values)
        if len(self.cycles) >= max(1, self.buffer_samples // 100):
            self.flush_series()

    def on_openings(self, s, t, pos, pairs):
        if s == self.s:
            self.rec.log_openings(t, pos, pairs)

    def on_frame(self, s, timeline, t, snap):
        if s != self.s:
            return
        if timeline == "setup_time":
            self.setup_frames.append((t, snap))
            return
        self._log_frame(t, snap)

    # -- writing ------------------------------------------------------------------------
    def _log_frame(self, t: float, snap: Snapshot) -> None:
        value = None
        if self.pos_start is not None:
            value = snap.pos[:, 1] - self.pos_start[:, 1]  # residual vertical displacement, m
        self.rec.log_frame(t, snap.pos, snap.angle, sleeper_y=snap.sleeper_y,
                           grain_value=value, contact_pairs=snap.contact_pairs)
        # frame at t belongs to cycle floor(t f) + 1 (t = 0 opens cycle 1)
        if self.grid is not None and t >= 0 and int(t * self.frequency) + 1 >= self.fields_start:
            self.grid.add(self.sim.outlines(self.s, snap), snap.pos,
                          contact_counts(snap.contact_pairs, self.n))

    def _map_grid(self, height: float | None = None):
        """The maps' grid: the container's width, up to the bed's top at the start of
        loading plus two grain sizes (the heave beside the sleeper)."""
        st = self.sim.states[self.s]
        sc = st.scene
        if height is None:
            top = float(self.sim.outlines(self.s)[..., 1].max()) + 4.0 * sc.grains.r_max
            height = min(top, sc.container.height)
        return MapGrid(sc.container.width, height, default_cell(st.grains["area"]))

    def write_fields(self) -> None:
        """The maps averaged so far, as static ``/fields`` entities."""
        if self.grid is None or self.grid.frames == 0:
            return
        extent = tuple(self.grid.extent)
        self.rec.log_field("coordination", self.grid.coordination(), extent,
                           unit="contacts per grain")
        self.rec.log_field("solid_fraction", self.grid.solid_fraction(), extent, unit="1")

    # -- what a checkpoint must carry ---------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        out = {"pos_start": self.pos_start}
        if self.energy_ref is not None:
            out["energy_ref"] = np.array([self.energy_ref[k] for k in BALANCE_CHANNELS])
        if self.grid is not None:
            out.update(fields_coord_sum=self.grid.coord_sum, fields_coord_n=self.grid.coord_n,
                       fields_solid=self.grid.solid,
                       fields_frames=np.array([self.grid.frames, self.grid.with_counts]),
                       fields_height=np.array([self.grid.height]))
        return out

    def restore_arrays(self, arrays) -> None:
        self.pos_start = np.asarray(arrays["pos_start"], dtype=np.float64)
        if "energy_ref" in arrays:
            self.energy_ref = dict(zip(BALANCE_CHANNELS, map(float, arrays["energy_ref"])))
        if "fields_solid" in arrays:
            self.grid = self._map_grid(float(arrays["fields_height"][0]))
            self.grid.coord_sum = np.array(arrays["fields_coord_sum"], dtype=np.float64)
            self.grid.coord_n = np.array(arrays["fields_coord_n"], dtype=np.float64)
            self.grid.solid = np.array(arrays["fields_solid"], dtype=np.float64)
            self.grid.frames, with_counts = (int(v) for v in arrays["fields_frames"])
            self.grid.with_counts = bool(with_counts)

    def flush_setup(self) -> None:
        """Write the buffered set-up phases at negative times (their end is t = 0)."""
        t, cols = self.setup_samples.take()
        if t is None and not self.setup_frames:
            return
        t_end = max([t.max()] if t is not None else [] + [f[0] for f in self.setup_frames])
        if t is not None:
            self.rec.log_series(t - t_end, {path: cols[k] for k, path in SETUP_PATHS.items()})
        for tf, snap in self.setup_frames:
            self._log_frame(tf - t_end, snap)
        self.setup_frames = []

    def flush_series(self) -> None:
        self.last_flush = wallclock.monotonic()
        t, cols = self.samples.take()
        if t is not None:
            paths = dict(SAMPLE_PATHS, **(ENERGY_PATHS if self.energy else {}))
            self.rec.log_series(t, {paths[k]: v for k, v in cols.items()})
        n, cols = self.cycles.take()
        if n is not None:
            self.rec.log_cycles(n.astype(np.int64), {CYCLE_PATHS[k]: v for k, v in cols.items()})

    def close(self) -> None:
        self.flush_setup()
        self.flush_series()
        self.write_fields()
        self.rec.flush()


def _fmt(v) -> str:
    if isinstance(v, float) or isinstance(v, np.floating):
        return f"{float(v):.6g}"
    return str(v)


class ProgressObserver(Observer):
    """A progress bar (cycles, simulated time, steps/s, ETA) on a TTY, plain lines elsewhere."""

    def __init__(self, stream=None, every_s: float = 10.0):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s
        self.bar = None
        self.phase = None
        self.last_line = None  # the perf_counter of the last plain line; None: say at once
        self.t0 = wallclock.perf_counter()

    def on_progress(self, done, total, info):
        phase = info.get("phase", "")
        if phase != self.phase:
            self._close_bar()
            self.phase = phase
            self.t0 = wallclock.perf_counter()
            self.last_line = None  # a new phase says so at once
            if self.tty and phase == "loading":
                from tqdm import tqdm

                self.bar = tqdm(total=int(total), unit="cycle", desc="loading",
                                file=self.stream, dynamic_ncols=True)
        if self.bar is not None:
            self.bar.n = int(done)
            self.bar.set_postfix_str(f"t={info.get('time', 0):.3f} s, "
                                     f"{info.get('steps_per_s', 0):,.0f} steps/s",
                                     refresh=False)
            self.bar.refresh()
            return
        now = wallclock.perf_counter()
        if (self.last_line is None or now - self.last_line >= self.every_s
                or done >= total):
            self.last_line = now
            elapsed = now - self.t0
            if phase == "loading":
                eta = elapsed / done * (total - done) if done else math.nan
                print(f"[{phase}] cycle {int(done)}/{int(total)}, t = {info.get('time', 0):.4g} s,"
                      f" {info.get('steps_per_s', 0):,.0f} steps/s, elapsed {elapsed:.0f} s,"
                      f" ETA {eta:.0f} s", file=self.stream, flush=True)
            else:
                print(f"[{phase}] simulated {info.get('setup_time', 0):.4g} s, elapsed "
                      f"{elapsed:.0f} s", file=self.stream, flush=True)

    def _close_bar(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def close(self):
        self._close_bar()


@dataclass
class RunResult:
    """What a finished (or stopped) run reports."""

    scene: Scene
    out: Path | None
    bed: dict = field(default_factory=dict)
    deposition: dict = field(default_factory=dict)
    static: dict = field(default_factory=dict)
    cycles: np.ndarray | None = None
    cycle_settlement: np.ndarray | None = None
    cycle_permanent: np.ndarray | None = None
    cycle_peak_acc: np.ndarray | None = None
    cycle_acc_amplitude: np.ndarray | None = None
    openings: int = 0
    wall_time: dict = field(default_factory=dict)
    stop_reason: str = "completed"
    provenance: dict = field(default_factory=dict)  # what made it (tigrain.io.provenance)


class _Collector(Observer):
    """Keeps scene ``s``'s per-cycle series and counts in memory for the end summary."""

    def __init__(self, s: int = 0):
        self.s = s
        self.cycles = _Columns()
        self.openings = 0

    def on_cycles(self, s, n, values):
        if s == self.s:
            self.cycles.add(n, values)

    def on_openings(self, s, t, pos, pairs):
        if s == self.s:
            self.openings += len(t)


#: Identifies a checkpoint of :func:`run_scene`, and its layout version (the engine's
#: state layout, :attr:`tigrain.engine.Engine.STATE_VERSION`: 4 added the pair gaps).
CHECKPOINT_KIND = "tigrain run checkpoint"
CHECKPOINT_FORMAT = 2

#: Bytes hashed at each end of the recording's kept part to tie a checkpoint to its file.
_FINGERPRINT_BYTES = 1 << 16


def checkpoint_path(out: str | Path) -> Path:
    """Where the checkpoint of the recording ``out`` lives: ``OUT.rrd`` -> ``OUT.ckpt.npz``."""
    return Path(out).with_suffix(".ckpt.npz")


def _fingerprint(path: Path, n_bytes: int) -> dict:
    """Length and hashes of both ends of the first ``n_bytes`` of ``path``."""
    with open(path, "rb") as f:
        head = f.read(min(n_bytes, _FINGERPRINT_BYTES))
        f.seek(max(0, n_bytes - _FINGERPRINT_BYTES))
        tail = f.read(n_bytes - max(0, n_bytes - _FINGERPRINT_BYTES))
    return {"bytes": int(n_bytes), "head_sha256": hashlib.sha256(head).hexdigest(),
            "tail_sha256": hashlib.sha256(tail).hexdigest()}


def run_scene(scene: Scene, out: str | Path | None, *, cycles: int | None = None,
              progress: bool = True, spawn: bool = False, connect: str | None = None,
              setups: str | Path | None = None) -> RunResult:
    """Generate, deposit, load and record one scene. ``out`` None records nothing.

    With a recording and ``record.checkpoint_cycles`` > 0, the state is saved beside it
    every that many load cycles (:func:`checkpoint_path`); :func:`resume_run` continues a
    run stopped after one. A checkpoint left by an earlier run at ``out`` is removed.
    ``setups``: a folder of set-ups shared by the runs of one bed
    (:func:`tigrain.protocol.setups.shared_setup`): the set-up stored there for this scene's bed is
    taken, else made and stored.
    """
    return _run([scene], [out], cycles=cycles, progress=progress, spawn=spawn,
                connect=connect, setups=setups)[0]


def run_batch(scenes: list[Scene], outs: list[str | Path], *, cycles: int | None = None,
              progress: bool = True) -> list[RunResult]:
    """Generate, deposit, load and record several scenes as one batch: one Engine (one
    compilation; the scenes must share :func:`tigrain.scene.compile_key`) advances them
    together, and scene k is recorded into ``outs[k]`` as :func:`run_scene` would record
    it alone (a scene's results do not depend on its batch: ``tests/test_batch.py``). All
    run ``cycles`` load cycles (default: their common ``load.cycles``).

    No checkpoints are written (an interrupted batch runs again). A scene that fails
    stops the batch: the :class:`~tigrain.errors.SimulationError` names it
    (``scene_index``), and every recording of the batch is closed unfinished.
    """
    if len(scenes) != len(outs) or not scenes:
        raise ValueError("run_batch needs one output path a scene, and at least one scene")
    if cycles is None and len({sc.load.cycles for sc in scenes}) > 1:
        raise ValueError("the scenes of a batch run the same number of load cycles: give "
                         "cycles, or batch scenes of equal load.cycles")
    return _run(list(scenes), list(outs), cycles=cycles, progress=progress, spawn=False,
                connect=None, checkpoints=False)


def check_resume(out: str | Path) -> tuple[Scene, dict, dict]:
    """The scene, checkpoint metadata and arrays to continue the recording ``out``.

    Raises :class:`RecordingError` saying what is wrong (no recording, no checkpoint, an
    unreadable one, one of another schema or tigrain version, one that does not belong to
    this file, a run with no cycle left). Reads files only: no Taichi.
    """
    out = Path(out)
    ckpt = checkpoint_path(out)
    if out.suffix != ".rrd":
        raise RecordingError(f"cannot resume '{out}': a recording ends in .rrd")
    if not out.is_file():
        raise RecordingError(f"cannot resume '{out}': no such recording")
    if not ckpt.is_file():
        raise RecordingError(
            f"cannot resume '{out}': there is no checkpoint '{ckpt}' beside it (the run completed, "
            "stopped before its first checkpoint, or ran with record.checkpoint_cycles = 0); "
            "run the scene again without --resume")
    try:
        extra, arrays = read_extra(ckpt)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise RecordingError(f"cannot resume '{out}': checkpoint '{ckpt}' is not readable ({exc})"
                             ) from None
    if extra.get("kind") != CHECKPOINT_KIND:
        raise RecordingError(f"cannot resume '{out}': '{ckpt}' is not a checkpoint of `tigrain run`")
    if extra.get("format") != CHECKPOINT_FORMAT:
        raise RecordingError(f"cannot resume '{out}': checkpoint '{ckpt}' has format "
                             f"{extra.get('format')!r}, this tigrain reads {CHECKPOINT_FORMAT}")
    schema, version = extra.get("schema_version"), extra.get("tigrain_version")
    if schema != SCHEMA_VERSION or version != __version__:
        raise RecordingError(
            f"cannot resume '{out}': it was started by tigrain {version} (recording schema "
            f"version {schema}); this is tigrain {__version__} (schema version {SCHEMA_VERSION}). "
            "A resumed run must be written by the release that started it: resume it with that "
            "release, or run the scene again")
    rec = extra["recording"]
    size = out.stat().st_size
    why = None
    if size < rec["bytes"]:
        why = f"the file holds {size} bytes, fewer than the {rec['bytes']} written at the checkpoint"
    elif _fingerprint(out, rec["bytes"]) != rec:
        why = "the file's content differs from the one the checkpoint was written with"
    if why:
        raise RecordingError(
            f"cannot resume '{out}': checkpoint '{ckpt}' does not belong to this recording "
            f"(written for recording id {extra.get('recording_id')} at cycle "
            f"{extra.get('cycles_done')}; {why}); run the scene again without --resume")
    if extra["cycles_done"] >= extra["cycles"]:
        raise RecordingError(f"cannot resume '{out}': the checkpoint is at the last cycle "
                             f"({extra['cycles']}); nothing is left to run")
    try:
        scene = scene_from_dict(tomllib.loads(extra["scene_toml"]))
    except (TigrainError, tomllib.TOMLDecodeError) as exc:
        raise RecordingError(f"cannot resume '{out}': the checkpoint's scene does not load "
                             f"({exc})") from None
    return scene, extra, arrays


def resume_run(out: str | Path, *, progress: bool = True, spawn: bool = False,
               connect: str | None = None) -> RunResult:
    """Continue the run recorded in ``out`` from its last checkpoint to the end.

    The recording is cut back to its length at the checkpoint and the rest of the run is
    appended with the same recording id; the scene and the number of cycles are the
    checkpoint's. Raises :class:`RecordingError` (from :func:`check_resume`) before any
    Taichi kernel runs when there is nothing valid to resume.
    """
    scene, extra, arrays = check_resume(out)
    return _run([scene], [out], cycles=int(extra["cycles"]), progress=progress, spawn=spawn,
                connect=connect, resume=(extra, arrays))[0]


def _earlier_processes(extra: dict) -> list[dict]:
    """The processes that wrote the parts of a run before its checkpoint (its key
    ``processes``), each through :func:`process_entry` (a missing value reads as unknown);
    a checkpoint written before they were kept names one unknown process."""
    entries = [e for e in extra.get("processes") or [] if isinstance(e, dict)]
    return [process_entry(e, e.get("from_cycle", 0)) for e in entries] or [
        process_entry({}, 0)]


def _run(scenes: list[Scene], outs: list, *, cycles: int | None, progress: bool,
         spawn: bool, connect: str | None, resume: tuple[dict, dict] | None = None,
         checkpoints: bool = True, setups: str | Path | None = None) -> list[RunResult]:
    """Run ``scenes`` as one batch, recording scene k into ``outs[k]`` (None: nothing).
    Checkpoints and ``resume`` are for a batch of one scene."""
    batch = _BatchRun(scenes, outs, cycles=cycles, progress=progress, resume=resume,
                      checkpoints=checkpoints)
    batch.open_recorders(spawn, connect)
    try:
        batch.simulate(setups)
    except BaseException as exc:
        batch.stopped(exc)
        raise
    finally:
        batch.release()
    return batch.finish()


class _BatchRun:
    """The parts of one batch's run (:func:`_run`): its recorders, its simulation, its
    checkpoints, and how it ends."""

    def __init__(self, scenes: list[Scene], outs: list, *, cycles: int | None,
                 progress: bool, resume: tuple[dict, dict] | None, checkpoints: bool):
        self.t_start = wallclock.perf_counter()
        self.scenes = scenes
        self.scene = scene = scenes[0]
        S = len(scenes)
        self.outs = [None if o is None else Path(o) for o in outs]
        self.recorders: list = [None] * S
        self.rec_obs: list = [None] * S
        self.restore = None
        self.ckpt = None
        self.sim = None
        self.every = scene.record.checkpoint_cycles if checkpoints and S == 1 else 0
        self.resume = resume
        self.extra, self.arrays = resume if resume is not None else ({}, {})
        self.wall_before = float(self.extra.get("wall_time_s", 0.0))
        # what made the run: this process, and those of the parts before a resume
        self.earlier = _earlier_processes(self.extra) if resume is not None else []
        self.from_cycle = int(self.extra.get("cycles_done", 0))
        self.mine = provenance(runtime.arch_in_use() if runtime.initialised() else "")
        self.prov = with_history(self.mine, self.earlier, self.from_cycle)
        self.collectors = [_Collector(k) for k in range(S)]
        if resume is not None:
            names = [k[len("cycle_"):] for k in self.arrays if k.startswith("cycle_")]
            self.collectors[0].cycles.add(self.arrays["cycles_n"],
                                          {k: self.arrays["cycle_" + k] for k in names})
            self.collectors[0].openings = int(self.extra.get("openings", 0))
        self.prog = ProgressObserver() if progress else None
        self.results = [RunResult(scene=sc, out=out, provenance=self.prov)
                        for sc, out in zip(scenes, self.outs)]
        self.n_cycles = scene.load.cycles if cycles is None else cycles

    def open_recorders(self, spawn: bool, connect: str | None) -> None:
        """A recorder a recorded scene (new, or continuing a checkpoint's recording), and
        the stop handlers that close them."""
        from .io.recorder import Recorder
        from .io.stop import install_stop_handlers

        extra = self.extra
        try:
            for k, (sc, out) in enumerate(zip(self.scenes, self.outs)):
                if out is None:
                    continue
                if checkpoint_path(out).is_dir():
                    raise RecordingError(f"cannot write checkpoints of '{out}': "
                                         f"'{checkpoint_path(out)}' is a folder")
                common = dict(scene=scene_to_flat(sc), scene_toml=scene_to_toml(sc),
                              version=__version__, schema_version=SCHEMA_VERSION,
                              spawn=spawn, connect=connect, provenance=self.prov,
                              drawn=sc.record.drawn)
                if self.resume is None:
                    self.recorders[k] = Recorder(out, **common)
                    checkpoint_path(out).unlink(missing_ok=True)  # an earlier run's
                else:
                    self.recorders[k] = Recorder(
                        out, recording_id=extra["recording_id"],
                        append_after=int(extra["recording"]["bytes"]), **common)
        except RecordingError as exc:  # a batch's later file: close the ones already open
            for recorder in self.recorders:
                if recorder is not None:
                    recorder.close(reason=f"error: RecordingError: {exc}", ok=False)
            raise
        if self.recorders[0] is not None and self.every > 0:
            self.ckpt = checkpoint_path(self.outs[0])
        live = [r for r in self.recorders if r is not None]
        if live:
            self.restore = install_stop_handlers(*live)

    def save_checkpoint(self, c: int) -> None:
        """The state after cycle ``c``, beside the recording flushed to that point."""
        recorder, obs, collector = self.recorders[0], self.rec_obs[0], self.collectors[0]
        obs.flush_series()
        n_bytes = recorder.flush(pin=True)  # the checkpoint refers to these bytes
        n, cols = collector.cycles.peek()
        meta = {
            "kind": CHECKPOINT_KIND, "format": CHECKPOINT_FORMAT,
            "tigrain_version": __version__, "schema_version": SCHEMA_VERSION,
            "recording_id": recorder.recording_id,
            "recording": _fingerprint(self.outs[0], n_bytes),
            "scene_toml": scene_to_toml(self.scene), "cycles": int(self.n_cycles),
            "cycles_done": int(c), "recorder": recorder.state(),
            "openings": int(collector.openings),
            "wall_time_s": self.wall_before + wallclock.perf_counter() - self.t_start,
            "processes": [*self.earlier, process_entry(self.mine, self.from_cycle)],
        }
        saved = {**obs.state_arrays(), "cycles_n": n.astype(np.int64)}
        saved.update({"cycle_" + k: v for k, v in cols.items()})
        try:
            self.sim.save_checkpoint(self.ckpt, meta, saved)
        except OSError as exc:
            raise RecordingError(
                f"cannot write checkpoint '{self.ckpt}': {exc.strerror or exc}; the run "
                f"stopped (the recording holds every cycle up to {c})") from None

    def simulate(self, setups: str | Path | None) -> None:
        """Build the simulation, set it up (or take a checkpoint's or a shared set-up's
        state) and run the load cycles."""
        self.sim = sim = Simulation(self.scenes)
        if not self.mine["arch"]:  # the backend is known once the engine is built
            self.mine["arch"] = runtime.arch_in_use()
            self.prov = with_history(self.mine, self.earlier, self.from_cycle)
            for r in self.results:
                r.provenance = self.prov
            for recorder in self.recorders:
                if recorder is not None:
                    recorder.set_provenance(self.prov)
        if self.resume is not None:
            sim.load_checkpoint(checkpoint_path(self.outs[0]))
        for k, recorder in enumerate(self.recorders):
            if recorder is not None:
                self.rec_obs[k] = RecordingObserver(recorder, sim, k)
        if self.resume is not None and self.rec_obs[0] is not None:
            self.rec_obs[0].restore_arrays(self.arrays)
            self.recorders[0].restore_state(self.extra["recorder"])
        sim.observer = Fanout(*self.rec_obs, self.prog, *self.collectors)
        if self.resume is None and setups is not None and len(self.scenes) == 1:
            from .protocol.setups import shared_setup

            shared_setup(sim, setups, progress=self.prog is not None)
        elif self.resume is None:
            sim.setup()
        for result, st in zip(self.results, sim.states):
            result.bed, result.deposition = st.equilibrium, st.deposition
            result.static = st.static
        if self.scene.sleeper.enabled and self.n_cycles > 0:
            sim.load_cycles(self.n_cycles,
                            checkpoint_every=self.every if self.ckpt is not None else 0,
                            on_checkpoint=self.save_checkpoint)
        else:
            for k in range(len(self.scenes)):  # writes the set-up frames
                sim.observer.on_phase(k, "loading", {"cycles": 0})
        for r in self.results:
            r.wall_time = dict(sim.wall_time)

    def stopped(self, exc: BaseException) -> None:
        """The run stopped on ``exc``: each open recording says why."""
        reason = _reason(exc)
        for r in self.results:
            r.stop_reason = reason
        for obs, recorder in zip(self.rec_obs, self.recorders):
            if recorder is None or recorder.closed:
                continue
            try:
                if obs is not None:
                    obs.close()
                recorder.close(reason=getattr(exc, "reason", reason), ok=False)
            except RecordingError:
                pass  # the recorder kept the file readable; the first error is the one to report

    def release(self) -> None:
        if self.prog is not None:
            self.prog.close()
        if self.restore is not None:
            self.restore()

    def finish(self) -> list[RunResult]:
        """The results, and each recording closed with its summary properties."""
        total = self.wall_before + wallclock.perf_counter() - self.t_start
        for result, collector, obs, recorder, out in zip(self.results, self.collectors,
                                                         self.rec_obs, self.recorders,
                                                         self.outs):
            n, cols = collector.cycles.take()
            if n is not None:
                result.cycles = n.astype(int)
                result.cycle_settlement = cols["settlement"]
                result.cycle_permanent = cols["permanent_contacts"]
                result.cycle_peak_acc = cols["peak_acceleration"]
                result.cycle_acc_amplitude = cols["acceleration_amplitude"]
            result.openings = collector.openings
            result.wall_time["total"] = total
            if recorder is not None:
                obs.close()
                set_setup_properties(recorder, result.bed, result.deposition, result.static)
                recorder.set_property("wall_time_s", total)
                recorder.close(reason="completed", ok=True, footer=False)
                checkpoint_path(out).unlink(missing_ok=True)  # before add_footer rewrites it
                recorder.add_footer()
        return self.results


def set_setup_properties(recorder, bed: dict, deposition: dict, static: dict) -> None:
    """The set-up's summary properties of a recording: the bed's equilibrium state
    (``bed.*``), each set-up phase's simulated time to its criterion and, if it was damped,
    when the damping came on (``setup.*``; ``docs/recording.md``)."""
    for k, v in bed.items():
        recorder.set_property(f"bed.{k}", float(v))
    for name, phase in (("deposition", deposition), ("static", static)):
        if "time" in phase:
            recorder.set_property(f"setup.{name}_time_s", float(phase["time"]))
        if phase.get("damped_from") is not None:
            recorder.set_property(f"setup.{name}_damped_from_s", float(phase["damped_from"]))


def _reason(exc: BaseException) -> str:
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (KeyboardInterrupt)"
    if isinstance(exc, SystemExit):
        return f"stopped ({exc})"
    return f"error: {type(exc).__name__}: {exc}"
