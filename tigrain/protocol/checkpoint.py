"""The one store of a simulation's state: checkpoints of runs, shared set-ups, the bench's beds.

A state is the engine's fields (``Engine.STATE_FIELDS``), the scenes' run-time parameter
rows and each scene's host bookkeeping (``Simulation.HOST_FIELDS``). :func:`save_state`
writes it as one ``.npz`` (atomically: a temporary file renamed over the target) with
JSON-able ``extra`` values and named ``arrays`` beside it; :func:`read_state` and
:func:`read_extra` read it back. A resumed run, a shared set-up (:mod:`tigrain.protocol.setups`)
and the bench's settled bed (``tigrain bench``) all keep their states this way.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..engine.layout import N_PARAMS
from ..errors import SimulationError

__all__ = ["STORE_FORMAT", "save_state", "read_state", "read_extra", "jsonable"]

#: Version of the stored layout (bumped when a file of the previous one cannot be read).
STORE_FORMAT = 1


def save_state(path, fields: dict[str, np.ndarray], params: np.ndarray, host: list[dict],
               compile_key: str, scenes: list[str], extra: dict | None = None,
               arrays: dict[str, np.ndarray] | None = None) -> None:
    """Write a state to ``path`` (.npz), atomically. ``extra`` (JSON-able) and ``arrays``
    are stored beside it for the caller and come back from :func:`read_extra`. A failed
    write leaves the previous file."""
    meta = {"format": STORE_FORMAT, "host": host, "compile_key": compile_key,
            "scenes": scenes, "extra": extra or {}}
    tmp = f"{path}.tmp"
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, params=params, meta=np.array(json.dumps(jsonable(meta))),
                                **{f"field_{k}": v for k, v in fields.items()},
                                **{f"extra_{k}": np.asarray(v) for k, v in (arrays or {}).items()})
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def read_state(path, n_scenes: int | None = None
               ) -> tuple[dict, dict[str, np.ndarray], np.ndarray]:
    """``(meta, engine fields, parameters)`` of a file written by
    :func:`save_state`; with ``n_scenes``, it must hold that many scenes."""
    import json

    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        fields = {k[6:]: data[k] for k in data.files if k.startswith("field_")}
        params = data["params"].copy()
    if params.shape[1] < N_PARAMS:  # written before the later parameters: they are off
        params = np.pad(params, ((0, 0), (0, N_PARAMS - params.shape[1])))  # (a sine load)
        if "param" in fields:  # the engine's copy of the same rows
            fields["param"] = params.astype(fields["param"].dtype)
    if n_scenes is not None and len(meta["host"]) != n_scenes:
        raise SimulationError(f"checkpoint {path} holds {len(meta['host'])} scenes, "
                              f"this run has {n_scenes}")
    return meta, fields, params


def read_extra(path) -> tuple[dict, dict[str, np.ndarray]]:
    """``(extra, arrays)`` stored with :func:`save_state`, without a
    Simulation (no Taichi); ``extra`` also gets the host bookkeeping under ``"host"``."""
    import json

    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        arrays = {k[6:]: data[k] for k in data.files if k.startswith("extra_")}
    extra = dict(meta.get("extra", {}))
    extra["host"] = meta["host"]
    return extra, arrays


def jsonable(v):
    """``v`` with numpy scalars made Python numbers, in nested dicts, lists and tuples."""
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v
