"""How scene values, properties and times are encoded in a recording.

Exact values travel as ``rr.AnyValues`` built from explicit ``pyarrow`` arrays (int64,
float64, bool, string; lists tagged :data:`~tigrain.io.schema.LIST_COMPONENT_TYPE`), so
they read back with their types; times are integer nanoseconds, rounded to the nearest.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

from ..errors import RecordingError
from .schema import LIST_COMPONENT_TYPE, NONE_KEYS_COMPONENT, TIMELINE_TIME

__all__ = ["flatten_scene", "typed_values", "seconds_to_ns", "time_column", "entity_path"]


def flatten_scene(scene: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings into dotted keys: ``{"load": {"f": 30}}`` -> ``{"load.f": 30}``."""
    flat: dict[str, Any] = {}
    for key, value in scene.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_scene(value, prefix=f"{name}."))
        else:
            flat[name] = value
    return flat


def _scalar_array(key: str, value: Any) -> pa.Array:
    """A one-element Arrow array with a stable type for a scene/property value."""
    if isinstance(value, (bool, np.bool_)):
        return pa.array([bool(value)], pa.bool_())
    if isinstance(value, (int, np.integer)):
        return pa.array([int(value)], pa.int64())
    if isinstance(value, (float, np.floating)):
        return pa.array([float(value)], pa.float64())
    if isinstance(value, str):
        return pa.array([value], pa.string())
    if isinstance(value, os.PathLike):
        return pa.array([os.fspath(value)], pa.string())
    raise RecordingError(
        f"scene/property value '{key}' = {value!r} ({type(value).__name__}): "
        "allowed are int, float, bool, str or a list of numbers/strings"
    )


def _list_array(key: str, value: Any) -> pa.Array:
    """An Arrow array holding the elements of a list-valued scene/property entry."""
    items = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
    if not items:
        return pa.array([], pa.float64())
    if all(isinstance(v, (bool, np.bool_)) for v in items):
        return pa.array([bool(v) for v in items], pa.bool_())
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in items):
        return pa.array([int(v) for v in items], pa.int64())
    if all(isinstance(v, (int, float, np.integer, np.floating)) for v in items):
        return pa.array([float(v) for v in items], pa.float64())
    if all(isinstance(v, str) for v in items):
        return pa.array(items, pa.string())
    raise RecordingError(
        f"scene/property value '{key}' = {value!r}: a list must hold only numbers, only bools or only strings"
    )


def typed_values(values: Mapping[str, Any]) -> rr.AnyValues:
    """``rr.AnyValues`` holding ``values`` with explicit Arrow types.

    Scalars become one-element arrays (int64, float64, bool, string); lists and tuples become
    arrays whose component is tagged :data:`LIST_COMPONENT_TYPE`; ``None`` values are listed in
    the :data:`NONE_KEYS_COMPONENT` component. Explicit ``pyarrow`` arrays bypass Rerun's
    process-wide AnyValues type registry, which would otherwise reject the same component name
    with different types on different entities.
    """
    out = rr.AnyValues()
    none_keys: list[str] = []
    for key, value in values.items():
        if value is None:
            none_keys.append(key)
        elif isinstance(value, (list, tuple, np.ndarray)):
            out.with_component_override(key, LIST_COMPONENT_TYPE, _list_array(key, value))
        else:
            out.with_component_from_data(key, _scalar_array(key, value))
    if none_keys:
        out.with_component_override(NONE_KEYS_COMPONENT, LIST_COMPONENT_TYPE, pa.array(none_keys, pa.string()))
    return out


def seconds_to_ns(t: Any) -> np.ndarray:
    """Seconds (float) to integer nanoseconds, rounded to nearest (Rerun's own conversion truncates)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def time_column(t: Any) -> rr.TimeColumn:
    """A ``time`` duration column from seconds, rounded to the nearest nanosecond."""
    return rr.TimeColumn(TIMELINE_TIME, duration=seconds_to_ns(t).astype("timedelta64[ns]"))


def entity_path(path: str) -> str:
    """Entity paths always start with '/'."""
    path = str(path).strip()
    if not path or path == "/":
        raise ValueError(f"invalid entity path {path!r}")
    return path if path.startswith("/") else f"/{path}"
