"""Set-ups shared by the runs of one bed.

A run's set-up (generation, gravity deposition, sleeper placement, static load) reads every
key of its scene but those the load cycles alone read: :data:`SETUP_FREE_KEYS`. The runs of
a sweep over the load's amplitude and frequency on one bed therefore start from the same
statically loaded bed: in a map of 18 loads a bed at 50 cycles, 27 % of the runs' wall
time went to setting up that bed again, 8 % with the set-ups shared (``docs/results.md``,
"The fully confined map over three beds").

:func:`shared_setup` makes the set-up once a key and folder: the first run computes it and
stores the engine's state, the host bookkeeping and every observation the set-up made (its
samples, frames and phase messages, replayed into the run's recorder); a run with the same
key restores it instead of computing it. A set-up is kept in the one store of states
(:mod:`tigrain.protocol.checkpoint`: ``setup-<key>.npz``), its observations beside the
state as named arrays. The state comes back to the bit, so the run's
load cycles and its recording's set-up are those of a run that made its own set-up
(``tests/test_setups.py``). The key holds a fingerprint of this package's source, so a
set-up stored by other code is never taken. Runs of one key on one machine wait for the
one that makes it (a file lock) rather than make it twice.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time as wallclock
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..locks import locked
from ..scene import Scene, scene_to_flat
from .checkpoint import jsonable, read_extra, read_state
from .observers import Fanout, Observer, Snapshot
from .simulation import Simulation

#: Keys that no phase before the load cycles reads: runs differing in them share a set-up.
SETUP_FREE_KEYS = ("name", "load.dF", "load.frequency", "load.form", "load.cycles")

#: Format of a stored set-up (what its ``extra`` holds beside the state).
SETUP_FORMAT = 2

_fingerprint: dict[str, str] = {}


def code_fingerprint() -> str:
    """SHA-1 of this package's Python source, its version and Taichi's and numpy's."""
    if "code" not in _fingerprint:
        import taichi

        h = hashlib.sha1(f"{__version__} {taichi.__version__} {np.__version__}".encode())
        from .. import __file__ as package_init

        root = Path(package_init).resolve().parent
        for path in sorted(root.rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
        _fingerprint["code"] = h.hexdigest()
    return _fingerprint["code"]


def setup_keys(scene: Scene) -> dict[str, Any]:
    """``scene``'s keys but :data:`SETUP_FREE_KEYS` (flat): two scenes share a set-up
    exactly when these are equal."""
    return {k: v for k, v in sorted(scene_to_flat(scene).items()) if k not in SETUP_FREE_KEYS}


def setup_key(scene: Scene) -> str:
    """The key of ``scene``'s set-up: its scene less the set-up-free keys, and the code."""
    text = json.dumps(setup_keys(scene), sort_keys=True, default=repr) + code_fingerprint()
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def setup_path(folder: str | os.PathLike[str], scene: Scene) -> Path:
    return Path(folder) / f"setup-{setup_key(scene)}.npz"


class _Tape(Observer):
    """The observations of scene 0's set-up, in order (progress lines are not kept)."""

    def __init__(self):
        self.calls: list[tuple[str, tuple]] = []

    def on_phase(self, s, phase, info):
        if s == 0:
            self.calls.append(("on_phase", (s, phase, dict(info))))

    def on_frame(self, s, timeline, t, snap):
        if s == 0:
            self.calls.append(("on_frame", (s, timeline, t, snap)))

    def on_samples(self, s, timeline, samples):
        if s == 0:
            self.calls.append(("on_samples", (s, timeline, {k: np.array(v) for k, v in
                                                            samples.items()})))


def _say(text: str, progress: bool) -> None:
    if progress:
        print(f"[set-up] {text}", file=sys.stderr, flush=True)


def shared_setup(sim: Simulation, folder: str | os.PathLike[str],
                 progress: bool = True) -> str:
    """Set up the one scene of ``sim`` from ``folder``'s stored set-up of its key, or make
    it (``sim.setup()``) and store it there. Returns ``"reused"`` or ``"made"``.

    A reused set-up replays its observations into ``sim.observer`` (a recording gets the
    set-up's series, frames and messages, then a ``set-up shared`` message naming the run
    that made it) and takes this scene's own parameters for what follows.
    """
    if len(sim.states) != 1:
        raise ValueError("a shared set-up is for a simulation of one scene")
    t0 = wallclock.perf_counter()
    scene = sim.scenes[0]
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = setup_path(folder, scene)
    with locked(path.with_suffix(".lock")):
        stored = _read(path)
        if stored is not None:
            _restore(sim, stored)
            sim.wall_time["setup"] = wallclock.perf_counter() - t0
            info = {"key": path.stem.removeprefix("setup-"), "made_by": stored["made_by"],
                    "wall_time_s": stored["wall_time_s"]}
            sim.observer.on_phase(0, "set-up shared", info)
            _say(f"taken from {path.name} (made by {stored['made_by']} in "
                 f"{stored['wall_time_s']:.1f} s)", progress)
            return "reused"
        tape = _Tape()
        observer = sim.observer
        sim.observer = Fanout(observer, tape)
        try:
            sim.setup()
        finally:
            sim.observer = observer
        _write(path, sim, tape)
        _say(f"stored as {path.name} for the runs of the same bed", progress)
        return "made"


_SNAPSHOT_ARRAYS = tuple(f.name for f in dataclasses.fields(Snapshot)
                         if f.name not in ("time", "sleeper_y"))


def _encode_tape(calls: list[tuple[str, tuple]]) -> tuple[list[dict], dict[str, np.ndarray]]:
    """The observations as JSON-able entries and named arrays: a frame's snapshot as its
    arrays, the samples of every ``on_samples`` call as one array a channel (the calls'
    lengths beside them)."""
    entries: list[dict] = []
    arrays: dict[str, np.ndarray] = {}
    samples: dict[str, list[np.ndarray]] = {}
    lengths: list[int] = []
    for k, (name, args) in enumerate(calls):
        if name == "on_phase":
            s, phase, info = args
            entries.append({"call": name, "s": s, "phase": phase, "info": jsonable(info)})
        elif name == "on_frame":
            s, timeline, t, snap = args
            entries.append({"call": name, "s": s, "timeline": timeline, "t": float(t),
                            "time": float(snap.time), "sleeper_y": snap.sleeper_y, "k": k})
            arrays.update({f"frame{k}_{f}": getattr(snap, f) for f in _SNAPSHOT_ARRAYS})
        else:
            s, timeline, values = args
            if samples and set(values) != set(samples):
                raise ValueError("set-up samples with different channels")
            for c, v in values.items():
                samples.setdefault(c, []).append(np.atleast_1d(v))
            lengths.append(len(next(iter(values.values()))))
            entries.append({"call": name, "s": s, "timeline": timeline})
    for c, parts in samples.items():
        arrays[f"samples_{c}"] = np.concatenate(parts)
    arrays["samples_lengths"] = np.array(lengths, dtype=np.int64)
    return entries, arrays


def _decode_tape(entries: list[dict], arrays: dict[str, np.ndarray]) -> list[tuple[str, tuple]]:
    channels = [k[len("samples_"):] for k in arrays if k.startswith("samples_")
                and k != "samples_lengths"]
    ends = np.cumsum(arrays["samples_lengths"])
    calls, n = [], 0
    for e in entries:
        if e["call"] == "on_phase":
            calls.append((e["call"], (e["s"], e["phase"], e["info"])))
        elif e["call"] == "on_frame":
            snap = Snapshot(time=e["time"], sleeper_y=e["sleeper_y"],
                            **{f: arrays[f"frame{e['k']}_{f}"] for f in _SNAPSHOT_ARRAYS})
            calls.append((e["call"], (e["s"], e["timeline"], e["t"], snap)))
        else:
            lo = 0 if n == 0 else int(ends[n - 1])
            values = {c: arrays[f"samples_{c}"][lo:int(ends[n])].copy() for c in channels}
            calls.append((e["call"], (e["s"], e["timeline"], values)))
            n += 1
    return calls


def _write(path: Path, sim: Simulation, tape: _Tape) -> None:
    entries, arrays = _encode_tape(tape.calls)
    extra = {"setup": {"format": SETUP_FORMAT, "code": code_fingerprint(),
                       "keys": setup_keys(sim.scenes[0]), "made_by": sim.scenes[0].name,
                       "wall_time_s": float(sim.wall_time["setup"])},
             "tape": entries}
    tmp = path.with_name(path.name + f".{os.getpid()}.npz")
    try:
        sim.save_checkpoint(tmp, extra=extra, arrays=arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _read(path: Path) -> dict | None:
    """The stored set-up at ``path``, or None when there is none this code can take (an
    unreadable or foreign file is left alone and made again over)."""
    if not path.is_file():
        return None
    try:
        extra, arrays = read_extra(path)
        meta, fields, params = read_state(path, 1)
    except Exception:  # noqa: BLE001 - a cache: whatever cannot be read is made again
        return None
    info = extra.get("setup", {})
    if info.get("format") != SETUP_FORMAT or info.get("code") != code_fingerprint():
        return None
    return {**info, "fields": fields, "params": params, "host": meta["host"],
            "tape": _decode_tape(extra["tape"], arrays)}


def _restore(sim: Simulation, doc: dict) -> None:
    sim.restore_state(doc["fields"], doc["params"], doc["host"], "a stored set-up")
    sim.write_params(0)  # this scene's own load (the set-up-free keys), phase flags kept
    sim.push_params()
    for name, args in doc["tape"]:
        getattr(sim.observer, name)(*args)
