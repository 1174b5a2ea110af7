"""Settled beds: a scene's bed after deposition and static load, made once and kept.

The bench (``tigrain bench``), the calibration study and other measurements start from a
deposited, statically loaded bed; :func:`settled_batch` deposits it once and keeps it in
the one store of states (:mod:`tigrain.protocol.checkpoint`) under
``$TIGRAIN_CACHE`` (default ``~/.cache/tigrain``), keyed on the scene and the state's
layout: a bed deposited by one version of the code serves the timing of another
(``benchmarks/paired.py`` times two codes on one bed), unlike the set-ups of runs
(:mod:`tigrain.protocol.setups`, keyed on the code too).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
from pathlib import Path

import numpy as np

from ..engine.layout import PARAM
from ..scene import load_scene, scene_to_toml
from .checkpoint import read_state

__all__ = ["cache_dir", "settled_simulation", "settled_batch", "scene_serial",
           "settled_cache_path", "replicate", "tiled_bed"]


def cache_dir() -> Path:
    return Path(os.environ.get("TIGRAIN_CACHE", Path.home() / ".cache" / "tigrain"))


def settled_simulation(scene_path: str, overrides: list[str], n_scenes: int):
    """A Simulation of n_scenes copies of the bed after deposition and static load."""
    scene = load_scene(scene_path, overrides)
    sims, _ = settled_batch([scene] * n_scenes)
    return scene, sims


def settled_batch(scenes):
    """A Simulation of ``scenes`` (one compiled layout; they may differ in run-time keys
    that the deposition and the static load do not use: the load's amplitude and
    frequency) each holding the first scene's bed after deposition and static load. The
    bed is deposited once and cached; returns (simulation, cache path)."""
    from .simulation import Simulation  # (Taichi: not for a caller that only reads keys)

    scene = scenes[0]
    n_scenes = len(scenes)
    sims = Simulation(list(scenes))
    path = settled_cache_path(scene)
    if not path.exists():
        print(f"bench: depositing the bed once (cached in {path.parent})",
              file=sys.stderr, flush=True)
        serial = scene_serial(scene)
        single = sims if n_scenes == 1 and serial == scene else Simulation([serial])
        single.setup()
        path.parent.mkdir(parents=True, exist_ok=True)
        single.save_checkpoint(path)
    if n_scenes == 1:
        sims.load_checkpoint(path)
    else:
        replicate(sims, path)
    return sims, path


def scene_serial(scene, arch: str | None = None):
    """``scene`` on the scene-serial schedule (and on ``arch``, if given): the bench's
    beds are deposited on it (the grain schedule's launch a stage would take far longer
    for 175 grains), whatever schedule then times them."""
    solver = dataclasses.replace(scene.solver, schedule="scene",
                                 arch=arch or scene.solver.arch)
    return dataclasses.replace(scene, solver=solver)


def settled_cache_path(scene) -> Path:
    """Where the settled bed of ``scene`` is cached. The engine's state fields are part of
    the key: a cache written by another version is never restored. The schedule and the
    arch are not: a bed is deposited on the scene-serial schedule (:func:`scene_serial`),
    and a bed deposited on a CPU serves a GPU run (copy ``$TIGRAIN_CACHE`` over)."""
    from ..engine.fields import STATE_FIELDS, STATE_VERSION  # (imports Taichi)

    key = scene_to_toml(scene_serial(scene, "cpu")) + repr((STATE_VERSION, STATE_FIELDS))
    digest = hashlib.sha1(key.encode()).hexdigest()[:12]
    return cache_dir() / f"settled-{scene.name}-{digest}.npz"


def replicate(sim, single_path: Path) -> None:
    """Fill every scene of a batch with the state of a one-scene checkpoint."""
    meta, arrays, params = read_state(single_path, 1)
    S = len(sim.states)
    shapes = {k: getattr(sim.engine, k).shape for k in arrays}
    sim.engine.restore_arrays({k: np.repeat(v, S, axis=0) if shapes[k][0] == S else v
                               for k, v in arrays.items()})
    sim.params = np.repeat(params, S, axis=0)
    sim.restore_host(meta["host"] * S)
    sim.push_params()


def tiled_bed(path: Path, copies: int):
    """Body-frame vertices (N, V, 2), positions (N, 2) and angles (N,) of ``copies``
    side-by-side copies of the one-scene bed cached at ``path``; odd copies mirrored."""
    with np.load(path) as data:
        q = data["field_grain_q"][0]
        body = data["field_grain_body"][0]
        width = float(data["params"][0, PARAM.WIDTH])
    mirrored = body[:, ::-1].copy()
    mirrored[..., 0] *= -1.0  # reflected in x, order reversed: still counter-clockwise
    shapes, pos, ang = [], [], []
    for c in range(copies):
        if c % 2 == 0:
            shapes.append(body)
            pos.append(np.stack([c * width + q[:, 0], q[:, 1]], axis=1))
            ang.append(q[:, 2])
        else:
            shapes.append(mirrored)
            pos.append(np.stack([(c + 1) * width - q[:, 0], q[:, 1]], axis=1))
            ang.append(-q[:, 2])
    return np.concatenate(shapes), np.concatenate(pos), np.concatenate(ang), width
