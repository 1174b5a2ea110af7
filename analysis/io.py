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
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from tigrain.io.drawing import Drawing
from tigrain.io.fields import contact_counts
from tigrain.io.schema import (APPLICATION_ID, CYCLE_PATHS, DRAWN_PATHS, DRAWN_SUFFIX,
                               PATH_CONTACTS, PATH_FIELDS, PATH_GRAINS, PATH_LOG, PATH_OPENINGS,
                               PATH_PAIRS, PATH_POSE, PATH_SCENE, PATH_SHAPE, PATH_SLEEPER,
                               PATH_WALLS, PROPERTIES_PATH, RESERVED_PROPERTIES, SAMPLE_PATHS,
                               SUPPORTED_SCHEMA_VERSIONS, TIMELINE_CYCLE, TIMELINE_TIME)

from ._chunks import (_ROW_ID, RecordingReadError, _as_numpy, _merge_static, _plain, _plain_dict,
                      _Source, _Temporal)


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

    def _pose_ids(self, tab: _Temporal, frames: int, count: int) -> np.ndarray:
        """(F, N) grain ids of the pose rows: the ``id`` component (schema 1 and 2), else the
        row order (schema 3 writes grain i at index i)."""
        if tab.has("id"):
            return tab.lists("id", np.int64)[0].reshape(frames, count)
        return np.broadcast_to(np.arange(count), (frames, count))

    def grain_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t (F,) s, pos (F, N, 2) m, angle (F, N) rad)``, float64 exactly as logged; grain i at index i."""
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        x, n = tab.lists("x", np.float64)
        y, _ = tab.lists("y", np.float64)
        a, _ = tab.lists("angle", np.float64)
        if len(n) and not np.all(n == n[0]):
            raise RecordingReadError(f"'{self.path}': /grains/pose frames have different grain counts {sorted(set(n))}")
        count = int(n[0]) if len(n) else 0
        frames = len(n)
        ids = self._pose_ids(tab, frames, count)
        pos = np.empty((frames, count, 2))
        ang = np.empty((frames, count))
        rows = np.arange(frames)[:, None]
        pos[rows, ids, 0] = x.reshape(frames, count)
        pos[rows, ids, 1] = y.reshape(frames, count)
        ang[rows, ids] = a.reshape(frames, count)
        return tab.seconds, pos, ang

    def pose_component(self, component: str, dtype: Any = np.float64) -> list[np.ndarray | None]:
        """A component of ``/grains/pose`` frame by frame: its (N,) values in grain order, or
        None in a frame that has none (e.g. ``value`` before the load starts)."""
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        frames = len(tab.index_values)
        if not tab.has(component):
            return [None] * frames
        v, n = tab.lists(component, dtype)
        ids = self._pose_ids(tab, frames, int(n.max(initial=0)))  # a frame that has it has every grain
        starts = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
        out: list[np.ndarray | None] = []
        for k in range(frames):
            if n[k] == 0:
                out.append(None)
                continue
            row = np.empty(int(n[k]), dtype=dtype)
            row[ids[k]] = v[starts[k]: starts[k] + n[k]]
            out.append(row)
        return out

    def _grain_component(self, component: str, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        if not tab.has(component):
            raise KeyError(f"/grains/pose in '{self.path}' has no '{component}' component (not logged)")
        v, n = tab.lists(component, dtype)
        frames, count = len(n), int(n[0]) if len(n) else 0
        if not np.all(n == count):
            raise KeyError(f"/grains/pose '{component}' is not logged in every frame of '{self.path}'")
        out = np.empty((frames, count), dtype=dtype)
        out[np.arange(frames)[:, None], self._pose_ids(tab, frames, count)] = v.reshape(frames, count)
        return tab.seconds, out

    def grain_values(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,), value (F, N))``: the per-grain colouring value given to ``log_frame`` (e.g. residual displacement, m)."""
        return self._grain_component("value", np.float64)

    def grain_contact_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,), count (F, N) int64)``: contacts per grain, grain and boundary contacts:
        as given to ``log_frame``, or counted from the frame's ``/contacts/pairs``."""
        tab = self._temporal(PATH_POSE, TIMELINE_TIME)
        if tab.has("contact_count") or not self.has_contact_pairs():
            return self._grain_component("contact_count", np.int64)
        t, pairs = self.contact_pairs()
        n = len(self.grain_shapes()[1])
        return t, np.stack([contact_counts(p, n) for p in pairs]) if len(pairs) else np.zeros((0, n), np.int64)

    def has_contact_pairs(self) -> bool:
        """True when the recording has each frame's contacts (``/contacts/pairs``, schema 3)."""
        return bool(self._temporals.get(PATH_PAIRS))

    def contact_pairs(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """``(t (F,) s, pairs)``: per frame an (M, 2) int64 array of the bodies in contact, grain
        ids ``0..N-1`` and boundaries ``N + k`` (N floor, N+1 side wall, N+2 symmetry plane,
        N+3 sleeper)."""
        tab = self._temporal(PATH_PAIRS, TIMELINE_TIME)
        i, n = tab.lists("i", np.int64)
        j, _ = tab.lists("j", np.int64)
        bounds = np.concatenate([[0], np.cumsum(n)])
        ij = np.stack([i, j], axis=-1)
        return tab.seconds, [ij[bounds[k]: bounds[k + 1]] for k in range(len(n))]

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
        """``(t (F,), strips)``: the float32 outlines drawn at ``/world/grains`` (closed: first
        vertex repeated), read from the file, or drawn from the poses as the recorder draws
        them (:class:`tigrain.io.drawing.Drawing`) when the file has no drawn layers."""
        if PATH_GRAINS not in self._timelines:
            t, pos, ang = self._frames_cached()
            verts, nverts = self.grain_shapes()
            drawing = Drawing(verts, nverts, (0.0, 0.0))
            frames = []
            for k in range(len(t)):
                strips = drawing.outlines(pos[k], ang[k])
                frames.append([np.asarray(s, dtype=np.float32).astype(np.float64) for s in strips])
            return t, frames
        tab = self._temporal(PATH_GRAINS, TIMELINE_TIME)
        strips = tab.column("LineStrips2D:strips")
        frames = []
        for row in strips:
            frames.append([np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in row.as_py()] if row.is_valid else [])
        return tab.seconds, frames

    def has_sleeper_frames(self) -> bool:
        """True when the frames hold the sleeper's height (``/world/sleeper`` ``y``)."""
        return any("y" in b.schema.names for b in self._temporals.get(PATH_SLEEPER, []))

    def sleeper_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t (F,) s, y (F,) m)``: height of the sleeper's bottom face in each frame, float64 exactly."""
        tab = self._temporal(PATH_SLEEPER, TIMELINE_TIME)
        y, n = tab.lists("y", np.float64)  # the rows with the height (a drawn box is a row of its own)
        return tab.seconds[n > 0], y

    def contact_frames(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """``(t (F,), segments)``: per frame an (M, 2, 2) array of the contact network's
        segments (grain-grain contacts, centroid to centroid), m: from ``/contacts/pairs`` and
        the poses, float64 exactly (schema 3), or the drawn ``/world/contacts`` (float32
        precision, schema 1 and 2)."""
        if self.has_contact_pairs():
            t, pos, _ = self._frames_cached()
            tp, pairs = self.contact_pairs()
            frame_of = {tk: k for k, tk in enumerate(t.tolist())}  # the pairs' frame: same time
            n = pos.shape[1]
            out = []
            for tk, ij in zip(tp.tolist(), pairs):
                p = pos[frame_of[tk]]
                g = ij[(ij[:, 0] < n) & (ij[:, 1] < n)]
                out.append(np.stack([p[g[:, 0]], p[g[:, 1]]], axis=1))
            return tp, out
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


def recordings_in(folder: str | os.PathLike[str]) -> list[Path]:
    """A folder's recordings: its ``*.rrd`` files, sorted by name, without the files of drawn
    layers only (``*.drawn.rrd``, written by ``tigrain view --drawn-to``)."""
    return sorted(q for q in Path(folder).glob("*.rrd") if q.is_file() and not q.name.endswith(DRAWN_SUFFIX))


def _run_paths(paths_or_folder: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[Path]:
    if isinstance(paths_or_folder, (str, os.PathLike)):
        p = Path(paths_or_folder)
        if p.is_dir():
            return recordings_in(p)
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
