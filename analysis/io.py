"""Read tigrain recordings (``.rrd``) back into numpy arrays and tables.

Needs only rerun-sdk, pyarrow and numpy, and the contract's names from
:mod:`tigrain.io.schema` (constants): no Taichi and no engine, so a notebook reads runs
without starting a simulation. The layout it reads is the recording contract
(``docs/recording.md``); the schema versions it understands are :data:`SUPPORTED_SCHEMA_VERSIONS`.

Entry points:

* :func:`load_run` -> :class:`Run` (one recording, numpy arrays per entity),
* :func:`load_runs` -> ``pyarrow.Table`` (one row per run: ids, stop reason, every scene
  parameter and summary property as its own column).

Times on ``time`` come back as float64 seconds (Rerun stores integer nanoseconds). Rows are
sorted by their index (Rerun does not guarantee row order), ties kept in write order.
A file whose last message is incomplete (a killed process) is read up to its last complete
message; ``Run.truncated`` says so.
"""

from __future__ import annotations

import os
import struct
import tempfile
import warnings
import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr

from tigrain.io.schema import (APPLICATION_ID, CYCLE_PATHS, DRAWN_PATHS, LIST_COMPONENT_TYPE,
                               NONE_KEYS_COMPONENT, PATH_FIELDS, PATH_LOG, PATH_OPENINGS,
                               PATH_POSE, PATH_SCENE, PATH_SHAPE, PATH_SLEEPER, PATH_WALLS,
                               PATH_CONTACTS, PATH_GRAINS, PROPERTIES_PATH, RESERVED_PROPERTIES,
                               SAMPLE_PATHS, SUPPORTED_SCHEMA_VERSIONS, TIMELINE_CYCLE,
                               TIMELINE_TIME)

_ROW_ID = "rerun.controls.RowId"
_SCALARS = "Scalars:scalars"


class RecordingReadError(ValueError):
    """A file that is not a readable tigrain recording, or one of a schema version this reader does not know."""


@dataclass(frozen=True)
class Field:
    """A gridded field written by ``Recorder.log_field``.

    ``values`` is (ny, nx) for a static field, or (F, ny, nx) with ``t`` (F,) seconds for a field
    logged at several times; row 0 is the bottom row (y = ymin). ``extent`` is
    (xmin, xmax, ymin, ymax) in m.
    """

    name: str
    values: np.ndarray
    extent: np.ndarray
    t: np.ndarray | None
    unit: str


@dataclass(frozen=True)
class LogEntry:
    """One ``/log`` message: ``t`` in s on ``time`` (None when logged before any time), level, text."""

    t: float | None
    level: str
    text: str


# ---------------------------------------------------------------------------------------------
# Low-level file access
# ---------------------------------------------------------------------------------------------


def _complete_prefix(path: Path) -> int | None:
    """Byte length of the complete messages of an ``.rrd`` whose tail is cut off; None if not cut.

    RRD framing: a 12-byte stream header (``RRF2`` + version + options), then messages of a
    16-byte header (kind u64, payload length u64, little-endian) and the payload; kind 0 ends a
    stream (a footer follows).
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or not head.startswith(b"RRF"):
            return None
        off = 12
        while off < size:
            f.seek(off)
            hdr = f.read(16)
            if len(hdr) < 16:
                return off
            kind, length = struct.unpack("<QQ", hdr)
            if off + 16 + length > size:
                return off
            if kind == 0:
                return None  # end of stream reached: nothing is cut off
            off += 16 + length
    return None


class _Source:
    """An ``.rrd`` opened for reading, repaired into a temporary copy when its tail is cut off."""

    def __init__(self, path: Path):
        self.path = path
        self.truncated = False
        self.read_path = path
        if not path.exists():
            raise FileNotFoundError(f"recording '{path}' does not exist")
        if path.is_dir():
            raise RecordingReadError(f"'{path}' is a folder, not a recording (use load_runs for a folder)")
        with open(path, "rb") as f:
            magic = f.read(4)
        if not magic.startswith(b"RRF"):
            raise RecordingReadError(f"'{path}' is not a Rerun recording (.rrd): it does not start with an RRD header")
        try:
            self.reader, self.store = self._open(path)
        except RuntimeError as exc:
            cut = _complete_prefix(path)
            if cut is None or cut <= 12:
                raise RecordingReadError(f"'{path}' is not a readable Rerun recording: {exc}") from exc
            tmp = tempfile.NamedTemporaryFile(prefix="tigrain-", suffix=".rrd", delete=False)
            with open(path, "rb") as f, tmp:
                remaining = cut
                while remaining > 0:
                    block = f.read(min(remaining, 1 << 24))
                    if not block:
                        break
                    tmp.write(block)
                    remaining -= len(block)
            self.read_path = Path(tmp.name)
            self._cleanup = weakref.finalize(self, os.unlink, tmp.name)
            self.truncated = True
            try:
                self.reader, self.store = self._open(self.read_path)
            except RuntimeError as exc2:
                raise RecordingReadError(f"'{path}' is not a readable Rerun recording: {exc2}") from exc2

    @staticmethod
    def _open(path: Path) -> tuple[Any, Any]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" warning for files of killed runs
            reader = rr.chunk.RrdReader(path)
            stores = reader.recordings()
        if not stores:
            raise RecordingReadError(f"'{path}' holds no recording (only blueprints?)")
        return reader, stores[0]

    def chunks(self, *, content: str | None = None, is_static: bool | None = None) -> Iterable[Any]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stream = self.reader.stream(store=self.store)
            if content is not None or is_static is not None:
                stream = stream.filter(content=content, is_static=is_static)
            yield from stream


def _data_columns(batch: pa.RecordBatch) -> list[pa.Field]:
    return [f for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"]


def _index_columns(batch: pa.RecordBatch) -> list[str]:
    return [f.name for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"index"]


def _merge_static(batches: Sequence[pa.RecordBatch]) -> dict[str, tuple[Any, pa.Field]]:
    """Component -> (last non-null list value, field) over all static rows, in write (RowId) order."""
    rows: list[tuple[bytes, str, Any, pa.Field]] = []
    for b in batches:
        row_ids = b.column(_ROW_ID).to_pylist()
        for f in _data_columns(b):
            col = b.column(f.name)
            for k in range(b.num_rows):
                if col[k].is_valid:
                    rows.append((row_ids[k], f.name, col[k], f))
    rows.sort(key=lambda r: r[0])
    out: dict[str, tuple[Any, pa.Field]] = {}
    for _, name, value, f in rows:
        out[name] = (value, f)
    return out


def _plain(value: Any, f: pa.Field) -> Any:
    """A static component's list value as a Python value (scalar unless tagged as a list)."""
    items = value.as_py()
    ctype = (f.metadata or {}).get(b"rerun:component_type", b"").decode()
    if ctype == LIST_COMPONENT_TYPE:
        return list(items)
    if isinstance(items, list) and len(items) == 1:
        return items[0]
    return items


def _plain_dict(merged: dict[str, tuple[Any, pa.Field]]) -> dict[str, Any]:
    out = {name: _plain(v, f) for name, (v, f) in merged.items() if name != NONE_KEYS_COMPONENT}
    if NONE_KEYS_COMPONENT in merged:
        for key in merged[NONE_KEYS_COMPONENT][0].as_py():
            out[key] = None
    return out


def _as_numpy(value: Any, dtype: Any) -> np.ndarray:
    arr = value.values if hasattr(value, "values") else pa.array(value.as_py())
    return np.asarray(arr.to_numpy(zero_copy_only=False), dtype=dtype)


class _Temporal:
    """The rows of one temporal entity, concatenated and sorted by one index."""

    def __init__(self, path: str, batches: Sequence[pa.RecordBatch], index: str):
        usable = [b for b in batches if index in b.schema.names]
        if not usable:
            raise KeyError(f"entity '{path}' has no rows on timeline '{index}'")
        table = pa.concat_tables([pa.Table.from_batches([b]) for b in usable], promote_options="default")
        ids = np.asarray(table.column(_ROW_ID).combine_chunks().to_numpy(zero_copy_only=False), dtype="S16")
        idx = table.column(index).combine_chunks()
        if pa.types.is_duration(idx.type) or pa.types.is_timestamp(idx.type):
            idx = idx.cast(pa.int64())
        index_values = np.asarray(idx.to_numpy(zero_copy_only=False), dtype=np.int64)
        order = np.lexsort((ids, index_values))
        self.path = path
        self.index = index
        self.table = table.take(pa.array(order))
        self.index_values = index_values[order]

    @property
    def seconds(self) -> np.ndarray:
        """The ``time`` index in seconds (float64)."""
        return self.index_values / 1e9

    def has(self, component: str) -> bool:
        return component in self.table.schema.names

    def column(self, component: str) -> pa.ListArray:
        if not self.has(component):
            raise KeyError(f"entity '{self.path}' has no component '{component}' (has: {', '.join(self.components())})")
        return self.table.column(component).combine_chunks()

    def components(self) -> list[str]:
        return [f.name for f in self.table.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"]

    def scalars(self, component: str = _SCALARS) -> np.ndarray:
        """One float64 per row (NaN for an empty or null row)."""
        lists = self.column(component)
        lengths = pc.list_value_length(lists).fill_null(0).to_numpy(zero_copy_only=False)
        flat = np.asarray(pc.list_flatten(lists).to_numpy(zero_copy_only=False), dtype=np.float64)
        if np.all(lengths == 1):
            return flat
        out = np.full(len(lengths), np.nan)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        has = lengths > 0
        out[has] = flat[starts[has]]
        return out

    def lists(self, component: str, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
        """(flat values, per-row lengths) of a list component."""
        lists = self.column(component)
        lengths = pc.list_value_length(lists).fill_null(0).to_numpy(zero_copy_only=False).astype(np.int64)
        flat = pc.list_flatten(lists)
        while pa.types.is_list(flat.type) or pa.types.is_fixed_size_list(flat.type) or pa.types.is_large_list(flat.type):
            flat = pc.list_flatten(flat)
        return np.asarray(flat.to_numpy(zero_copy_only=False), dtype=dtype), lengths


def _check_identity(path: Path, application_id: str, props: dict[str, Any]) -> int:
    if application_id != APPLICATION_ID:
        raise RecordingReadError(
            f"'{path}' is a Rerun recording of application '{application_id}', not a tigrain recording"
        )
    if "schema_version" not in props:
        raise RecordingReadError(f"'{path}' has no schema_version property: not a tigrain recording (or cut off at its start)")
    version = props["schema_version"]
    if not isinstance(version, int) or version not in SUPPORTED_SCHEMA_VERSIONS:
        supported = ", ".join(str(v) for v in SUPPORTED_SCHEMA_VERSIONS)
        raise RecordingReadError(
            f"'{path}' has recording schema version {version!r}, which this reader does not support "
            f"(supported: {supported}); use the tigrain release that wrote it"
        )
    return version


def _read_properties(statics: dict[str, list[pa.RecordBatch]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(flat properties, scene) from the ``/__properties/**`` entities."""
    props: dict[str, Any] = {}
    scene: dict[str, Any] = {}
    for entity, batches in statics.items():
        if entity == PROPERTIES_PATH:
            merged = _plain_dict(_merge_static(batches))
            for key, value in merged.items():
                short = key.split(":", 1)[-1]
                props[f"recording.{short}"] = value
        elif entity.startswith(PROPERTIES_PATH + "/"):
            name = entity[len(PROPERTIES_PATH) + 1 :]
            merged = _plain_dict(_merge_static(batches))
            if name == "scene":
                scene = merged
                props["scene"] = dict(merged)
            elif set(merged) == {"value"}:
                props[name] = merged["value"]
            else:
                props[name] = merged
    return props, scene


# ---------------------------------------------------------------------------------------------
# Run
# ---------------------------------------------------------------------------------------------


class Run:
    """One recording, read back. Build it with :func:`load_run`.

    Attributes
    ----------
    path, recording_id, application_id:
        Where and what it is.
    properties:
        Flat dict of the recording properties: ``tigrain_version``, ``schema_version``,
        ``stop_reason``, ``ok``, every summary property set with ``Recorder.set_property``,
        ``scene`` (a dict), and Rerun's ``recording.name`` / ``recording.start_time`` (ns).
    scene:
        Flat dict of the resolved typed scene parameters (``{"grains.count": 175, ...}``).
    scene_toml:
        Text of the resolved scene file.
    schema_version, tigrain_version:
        From the properties.
    provenance:
        What made the run (``git_commit``, ``git_modified``, the libraries' versions, the
        machine, ``arch``; docs/recording.md), a dict; empty for recordings written before
        it was recorded.
    stop_reason:
        Why the run stopped (``"completed"``, ``"interrupted (KeyboardInterrupt)"``,
        ``"terminated by SIGTERM"``, ``"error: ..."``), or None if it never closed (killed).
    ok:
        True only for a run that closed normally.
    truncated:
        True when the file ended inside a message (read up to its last complete message).
    """

    def __init__(self, path: Path, *, static_only: bool = False):
        self.path = path
        self._source = _Source(path)
        self.truncated = self._source.truncated
        self.application_id: str = self._source.store.application_id
        self.recording_id: str = self._source.store.recording_id
        self._statics: dict[str, list[pa.RecordBatch]] = {}
        self._temporals: dict[str, list[pa.RecordBatch]] = {}
        self._timelines: dict[str, set[str]] = {}
        self._cache: dict[tuple[str, str], _Temporal] = {}
        for ch in self._source.chunks(is_static=True if static_only else None):
            entity = ch.entity_path
            self._timelines.setdefault(entity, set()).update(ch.timeline_names)
            if ch.is_static:
                self._statics.setdefault(entity, []).append(ch.to_record_batch())
            elif entity not in DRAWN_PATHS:
                self._temporals.setdefault(entity, []).append(ch.to_record_batch())
        self.properties, self.scene = _read_properties(self._statics)
        self.schema_version = _check_identity(path, self.application_id, self.properties)
        self.tigrain_version: str | None = self.properties.get("tigrain_version")
        prov = self.properties.get("provenance")
        self.provenance: dict[str, Any] = dict(prov) if isinstance(prov, dict) else {}
        self.stop_reason: str | None = self.properties.get("stop_reason")
        self.ok: bool = bool(self.properties.get("ok", False)) and self.stop_reason is not None
        scene_static = self._static_values(PATH_SCENE, missing_ok=True, raw=True)
        text = scene_static.get("TextDocument:text")
        self.scene_toml: str = _plain(*text) if text else ""

    # ------------------------------------------------------------------ entity access

    def __repr__(self) -> str:
        return (
            f"Run('{self.path}', recording_id='{self.recording_id}', stop_reason={self.stop_reason!r}, "
            f"schema_version={self.schema_version})"
        )

    def entities(self) -> list[str]:
        """Entity paths in the recording (recording properties excluded), sorted."""
        return sorted(e for e in self._timelines if not e.startswith(PROPERTIES_PATH))

    def timelines(self, path: str) -> list[str]:
        """Timelines an entity has rows on (empty for a static-only entity)."""
        self._require(path)
        return sorted(self._timelines[path])

    @property
    def summary(self) -> dict[str, Any]:
        """Summary properties (``Recorder.set_property``), without the reserved ones."""
        return {
            k: v
            for k, v in self.properties.items()
            if k not in RESERVED_PROPERTIES and not k.startswith("recording.")
        }

    def _require(self, path: str) -> None:
        if path not in self._timelines:
            available = ", ".join(self.entities())
            raise KeyError(f"entity '{path}' is not in recording '{self.path}'; available: {available}")

    def _static_values(self, path: str, *, missing_ok: bool = False, raw: bool = False) -> dict[str, Any]:
        if path not in self._statics:
            if missing_ok:
                return {}
            self._require(path)
            raise KeyError(f"entity '{path}' has no static data in recording '{self.path}'")
        merged = _merge_static(self._statics[path])
        return merged if raw else _plain_dict(merged)

    def _temporal(self, path: str, index: str) -> _Temporal:
        key = (path, index)
        if key not in self._cache:
            self._require(path)
            if path in DRAWN_PATHS:
                batches = [c.to_record_batch() for c in self._source.chunks(content=path) if not c.is_static]
            else:
                batches = self._temporals.get(path, [])
            if not any(index in b.schema.names for b in batches):
                other = sorted(self._timelines[path] - {"log_time"})
                hint = f"; it is on {', '.join(other)}" if other else "; it has static data only"
                if index == TIMELINE_TIME and TIMELINE_CYCLE in other:
                    hint += " (use cycle_series)"
                raise KeyError(f"entity '{path}' has no rows on timeline '{index}'{hint}")
            self._cache[key] = _Temporal(path, batches, index)
        return self._cache[key]

    def static(self, path: str) -> dict[str, Any]:
        """The static components of an entity as Python values (component name -> value)."""
        return self._static_values(path)

    # ------------------------------------------------------------------ scalars

    def series(self, path: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, values)`` of a scalar entity on ``time``: float64 s and float64 values, sorted by t."""
        tab = self._temporal(path, TIMELINE_TIME)
        return tab.seconds, tab.scalars()

    def cycle_series(self, path: str) -> tuple[np.ndarray, np.ndarray]:
        """``(n, values)`` of a scalar entity on ``cycle``: int64 cycle indices and float64 values."""
        tab = self._temporal(path, TIMELINE_CYCLE)
        return tab.index_values.copy(), tab.scalars()

    def unit(self, path: str) -> str:
        """The unit written next to a scalar entity ("" if none)."""
        return str(self._static_values(path, missing_ok=True).get("unit", ""))

    def description(self, path: str) -> str:
        """The description written next to a scalar entity ("" if none)."""
        return str(self._static_values(path, missing_ok=True).get("description", ""))

    @property
    def settlement(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, h)``: sleeper settlement h(t), m (``/sleeper/settlement``)."""
        return self.series(SAMPLE_PATHS["settlement"])

    @property
    def force(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, F)``: applied load, N (``/sleeper/force``)."""
        return self.series(SAMPLE_PATHS["force"])

    @property
    def acceleration(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, a)``: sleeper acceleration, m/s2 up positive (``/sleeper/acceleration``)."""
        return self.series(SAMPLE_PATHS["sleeper_a"])

    @property
    def contact_count(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, count)``: active grain-grain contacts (``/contacts/count``)."""
        return self.series(SAMPLE_PATHS["contacts"])

    @property
    def permanent_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, z)``: contacts older than the age threshold (``/contacts/permanent``)."""
        return self.series(SAMPLE_PATHS["permanent"])

    @property
    def cycle_settlement(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, h)``: cycle-averaged settlement, m (``/cycles/settlement``)."""
        return self.cycle_series(CYCLE_PATHS["settlement"])

    @property
    def cycle_permanent_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, z)``: cycle-averaged permanent contacts (``/cycles/permanent_contacts``)."""
        return self.cycle_series(CYCLE_PATHS["permanent_contacts"])

    @property
    def cycle_peak_acceleration(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, a)``: peak sleeper acceleration per cycle, g (``/cycles/peak_acceleration``)."""
        return self.cycle_series(CYCLE_PATHS["peak_acceleration"])

    # ------------------------------------------------------------------ geometry

    def geometry(self) -> dict[str, float]:
        """Container and sleeper sizes, m: ``container_width``, ``container_height``, ``sleeper_width``, ``sleeper_height``."""
        walls = self._static_values(PATH_WALLS)
        sleeper = self._static_values(PATH_SLEEPER, missing_ok=True)
        if "width" in walls:  # schema 2
            out = {"container_width": float(walls["width"]), "container_height": float(walls["height"])}
        else:  # schema 1 named them after the scene keys
            out = {"container_width": float(walls["container_width"]),
                   "container_height": float(walls["container_height"])}
        if "width" in sleeper:
            out["sleeper_width"] = float(sleeper["width"])
            out["sleeper_height"] = float(sleeper["height"])
        return out

    def grain_shapes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (N, V, 2) float64 body frame, zero-padded; nverts (N,) int64)``."""
        raw = self._static_values(PATH_SHAPE, raw=True)
        counts = _as_numpy(raw["counts"][0], np.int64)
        flat = _as_numpy(raw["vertices"][0], np.float64).reshape(-1, 2)
        capacity = int(_as_numpy(raw["capacity"][0], np.int64)[0]) if "capacity" in raw else int(counts.max(initial=0))
        verts = np.zeros((len(counts), capacity, 2))
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        for i, (s, n) in enumerate(zip(starts, counts)):
            verts[i, :n] = flat[s : s + n]
        return verts, counts

    def grain_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t (F,) s, pos (F, N, 2) m, angle (F, N) rad)``, float64 exactly as logged; grain i at index i."""
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        x, n = tab.lists("x", np.float64)
        y, _ = tab.lists("y", np.float64)
        a, _ = tab.lists("angle", np.float64)
        ids, _ = tab.lists("id", np.int64)
        if len(n) and not np.all(n == n[0]):
            raise RecordingReadError(f"'{self.path}': /grains/pose frames have different grain counts {sorted(set(n))}")
        count = int(n[0]) if len(n) else 0
        frames = len(n)
        ids = ids.reshape(frames, count)
        pos = np.empty((frames, count, 2))
        ang = np.empty((frames, count))
        rows = np.arange(frames)[:, None]
        pos[rows, ids, 0] = x.reshape(frames, count)
        pos[rows, ids, 1] = y.reshape(frames, count)
        ang[rows, ids] = a.reshape(frames, count)
        return tab.seconds, pos, ang

    def _grain_component(self, component: str, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        if not tab.has(component):
            raise KeyError(f"/grains/pose in '{self.path}' has no '{component}' component (not logged)")
        v, n = tab.lists(component, dtype)
        ids, _ = tab.lists("id", np.int64)
        frames, count = len(n), int(n[0]) if len(n) else 0
        if not np.all(n == count):
            raise KeyError(f"/grains/pose '{component}' is not logged in every frame of '{self.path}'")
        out = np.empty((frames, count), dtype=dtype)
        out[np.arange(frames)[:, None], ids.reshape(frames, count)] = v.reshape(frames, count)
        return tab.seconds, out

    def grain_values(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,), value (F, N))``: the per-grain colouring value given to ``log_frame`` (e.g. residual displacement, m)."""
        return self._grain_component("value", np.float64)

    def grain_contact_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,), count (F, N) int64)``: contacts per grain given to ``log_frame``."""
        return self._grain_component("contact_count", np.int64)

    def grain_outlines(self, frame_index: int) -> list[np.ndarray]:
        """World outlines of frame ``frame_index``: one (nv, 2) float64 array per grain, rebuilt exactly.

        ``x = (px + cos(a) vx) - sin(a) vy``, ``y = (py + sin(a) vx) + cos(a) vy``, the same
        float64 operations as the recorder's drawing.
        """
        t, pos, ang = self._frames_cached()
        verts, nverts = self.grain_shapes()
        p = pos[frame_index]
        c = np.cos(ang[frame_index])[:, None]
        s = np.sin(ang[frame_index])[:, None]
        vx, vy = verts[..., 0], verts[..., 1]
        x = p[:, 0:1] + c * vx - s * vy
        y = p[:, 1:2] + s * vx + c * vy
        return [np.stack([x[i, : nverts[i]], y[i, : nverts[i]]], axis=-1) for i in range(len(nverts))]

    def _frames_cached(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not hasattr(self, "_frames"):
            self._frames = self.grain_frames()
        return self._frames

    def drawn_grain_outlines(self) -> tuple[np.ndarray, list[list[np.ndarray]]]:
        """``(t (F,), strips)``: the float32 outlines drawn at ``/world/grains`` (closed: first vertex repeated)."""
        tab = self._temporal(PATH_GRAINS, TIMELINE_TIME)
        strips = tab.column("LineStrips2D:strips")
        frames = []
        for row in strips:
            frames.append([np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in row.as_py()] if row.is_valid else [])
        return tab.seconds, frames

    def sleeper_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,) s, y (F,) m)``: height of the sleeper's bottom face in each frame, float64 exactly."""
        tab = self._temporal(PATH_SLEEPER, TIMELINE_TIME)
        return tab.seconds, tab.scalars("y")

    def contact_frames(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """``(t (F,), segments)``: per frame an (M, 2, 2) array of contact-network segments, m (float32 precision)."""
        tab = self._temporal(PATH_CONTACTS, TIMELINE_TIME)
        flat, lengths = tab.lists("LineStrips2D:strips", np.float64)
        # Each strip has 2 points; lengths counts strips per row.
        segments = flat.reshape(-1, 2, 2)
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        return tab.seconds, [segments[bounds[k] : bounds[k + 1]] for k in range(len(lengths))]

    # ------------------------------------------------------------------ events, fields, log

    def openings(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t (E,) s, pos (E, 2) m float64, pairs (E, 2) int64)`` of contact openings, sorted by t.

        Empty arrays when the run recorded no openings. Pair ids ``>= N`` are boundaries
        (N floor, N+1 side wall, N+2 symmetry plane, N+3 sleeper).
        """
        if PATH_OPENINGS not in self._timelines or not self._temporals.get(PATH_OPENINGS):
            return np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64)
        tab = self._temporal(PATH_OPENINGS, TIMELINE_TIME)
        x, n = tab.lists("x", np.float64)
        y, _ = tab.lists("y", np.float64)
        i, _ = tab.lists("i", np.int64)
        j, _ = tab.lists("j", np.int64)
        t = np.repeat(tab.seconds, n)
        return t, np.stack([x, y], axis=-1), np.stack([i, j], axis=-1)

    def fields(self) -> dict[str, Field]:
        """Gridded fields by name (path below ``/fields``), see :class:`Field`."""
        out: dict[str, Field] = {}
        for entity in self.entities():
            if not (entity == PATH_FIELDS or entity.startswith(PATH_FIELDS + "/")):
                continue
            name = entity[len(PATH_FIELDS) + 1 :] if entity.startswith(PATH_FIELDS + "/") else entity
            if entity in self._statics and "values" in self._static_values(entity, raw=True):
                raw = self._static_values(entity, raw=True)
                shape = tuple(_as_numpy(raw["shape"][0], np.int64))
                values = _as_numpy(raw["values"][0], np.float64).reshape(shape)
                out[name] = Field(name, values, _as_numpy(raw["extent"][0], np.float64), None, _plain(*raw["unit"]) if "unit" in raw else "")
            elif entity in self._temporals:
                tab = self._temporal(entity, TIMELINE_TIME)
                vals, _ = tab.lists("values", np.float64)
                shape, _ = tab.lists("shape", np.int64)
                ext, _ = tab.lists("extent", np.float64)
                frames = len(tab.seconds)
                shp = tuple(shape.reshape(frames, -1)[0]) if frames else (0, 0)
                unit_col = tab.column("unit").to_pylist() if tab.has("unit") else [[""]]
                out[name] = Field(
                    name,
                    vals.reshape((frames,) + shp),
                    ext.reshape(frames, 4)[-1] if frames else np.zeros(4),
                    tab.seconds,
                    (unit_col[-1] or [""])[0],
                )
        return out

    def log(self) -> list[LogEntry]:
        """Messages of ``/log`` in the order they were written."""
        if PATH_LOG not in self._timelines:
            return []
        batches = self._temporals.get(PATH_LOG, [])
        rows: list[tuple[bytes, float | None, str, str]] = []
        for b in batches:
            ids = b.column(_ROW_ID).to_pylist()
            times = b.column(TIMELINE_TIME).cast(pa.int64()).to_pylist() if TIMELINE_TIME in b.schema.names else [None] * b.num_rows
            texts = b.column("TextLog:text").to_pylist()
            levels = b.column("TextLog:level").to_pylist() if "TextLog:level" in b.schema.names else [None] * b.num_rows
            for k in range(b.num_rows):
                t = None if times[k] is None else times[k] / 1e9
                rows.append((ids[k], t, (levels[k] or [""])[0], (texts[k] or [""])[0]))
        rows.sort(key=lambda r: r[0])
        return [LogEntry(t, level, text) for _, t, level, text in rows]


def load_run(path: str | os.PathLike[str]) -> Run:
    """Read one tigrain recording.

    Raises ``FileNotFoundError`` for a missing file and :class:`RecordingReadError` for a file
    that is not a Rerun recording, not a tigrain recording, or of an unsupported schema version.
    """
    return Run(Path(path))


# ---------------------------------------------------------------------------------------------
# Tables of runs
# ---------------------------------------------------------------------------------------------


def _run_paths(paths_or_folder: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[Path]:
    if isinstance(paths_or_folder, (str, os.PathLike)):
        p = Path(paths_or_folder)
        if p.is_dir():
            return sorted(p.glob("*.rrd"))
        return [p]
    return [Path(p) for p in paths_or_folder]


def _column(values: list[Any]) -> pa.Array:
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], pa.string())


def load_runs(paths_or_folder: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> pa.Table:
    """One row per run: ``path``, ``recording_id``, ``application_id``, ``schema_version``,
    ``tigrain_version``, ``stop_reason``, ``ok``, ``truncated``, then every scene parameter as its
    own column (its dotted key), every summary property (its name; prefixed ``property.``
    if it collides with a scene key) and the provenance (``provenance.git_commit``, ...;
    null for recordings without it).

    ``paths_or_folder`` is a folder (all ``*.rrd`` in it, sorted by name), one file, or an
    iterable of files. Runs missing a parameter get a null there. Only static data is read.
    """
    fixed = ["path", "recording_id", "application_id", "schema_version", "tigrain_version", "stop_reason", "ok", "truncated"]
    rows: list[dict[str, Any]] = []
    scene_keys: dict[str, None] = {}
    summary_keys: dict[str, None] = {}
    prov_keys: dict[str, None] = {}
    for p in _run_paths(paths_or_folder):
        run = Run(p, static_only=True)
        row: dict[str, Any] = {
            "path": str(p),
            "recording_id": run.recording_id,
            "application_id": run.application_id,
            "schema_version": run.schema_version,
            "tigrain_version": run.tigrain_version,
            "stop_reason": run.stop_reason,
            "ok": run.ok,
            "truncated": run.truncated,
        }
        for k, v in run.scene.items():
            scene_keys.setdefault(k, None)
            row[("scene." + k) if k in fixed else k] = v
        for k, v in run.summary.items():
            name = ("property." + k) if (k in fixed or k in run.scene) else k
            summary_keys.setdefault(name, None)
            row[name] = v
        for k, v in run.provenance.items():
            prov_keys.setdefault("provenance." + k, None)
            row["provenance." + k] = v
        rows.append(row)
    names = fixed + [("scene." + k) if k in fixed else k for k in scene_keys]
    names += [k for k in summary_keys if k not in names]
    names += [k for k in prov_keys if k not in names]
    return pa.table({name: _column([r.get(name) for r in rows]) for name in names})


__all__ = [
    "APPLICATION_ID",
    "Field",
    "LogEntry",
    "RecordingReadError",
    "Run",
    "SUPPORTED_SCHEMA_VERSIONS",
    "load_run",
    "load_runs",
]
