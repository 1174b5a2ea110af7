"""Low-level access to an ``.rrd`` for :mod:`analysis.io`: the file opened (repaired into a
temporary copy when its tail is cut off), its chunks, static values merged, and the rows of
a temporal entity sorted by one index."""

from __future__ import annotations

import os
import struct
import tempfile
import warnings
import weakref
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr

from tigrain.io.schema import LIST_COMPONENT_TYPE, NONE_KEYS_COMPONENT

_ROW_ID = "rerun.controls.RowId"
_SCALARS = "Scalars:scalars"


class RecordingReadError(ValueError):
    """A file that is not a readable tigrain recording, or one of a schema version this reader does not know."""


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


