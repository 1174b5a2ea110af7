"""Sweep files: reading and checking them, and laying them out as runs with stable ids.

A sweep file (TOML, ``docs/sweeps.md``) names a base scene and the values to vary::

    name = "quick"                        # optional; default: the file's stem
    scene = "../scenes/quick.toml"        # base scene, relative to the sweep file
    [set]                                 # optional: fixed overrides of every run
    "load.cycles" = 5
    [grid]                                # optional: key -> list; every combination runs
    "load.frequency" = [20.0, 40.0]
    "load.dF" = [100.0, 200.0]
    [[runs]]                              # optional: a list of override tables, each
    id = "partial"                        # crossed with the whole grid; ``id`` names it
    "sleeper.width_fraction" = 0.5

Keys are scene keys (``section.key``, or ``seed``) written quoted (``"load.dF"``) or as TOML
dotted keys (``load.dF``); nested tables (``[set.load]``) are the same thing.
:func:`load_sweep` reads and checks the file (:class:`SweepError` for a mistake);
:func:`expand` lays the grid and the list out as runs with stable, readable ids made from
each run's own swept values (``f20_dF500``, ``partial_f20_dF500``): adding values to a grid
never renames the runs already made.
"""

from __future__ import annotations

import itertools
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from ..errors import SceneError, TigrainError
from ..scene import SECTION_TYPES

__all__ = ["SweepError", "Sweep", "load_sweep", "check_key", "expand", "run_id",
           "ID_NAMES", "PROCESS_KEYS", "SWEEP_KEYS"]

#: Top-level keys of a sweep file.
SWEEP_KEYS = ("name", "scene", "description", "set", "grid", "runs")

#: Short names of common keys in run ids; other keys use their last part (``mass``).
ID_NAMES = {
    "load.frequency": "f", "load.dF": "dF", "load.F0": "F0", "load.cycles": "N",
    "sleeper.width_fraction": "wf", "sleeper.mass": "ms", "grains.count": "n",
    "grains.r_min": "rmin", "grains.r_max": "rmax", "seed": "seed",
}

#: Scene keys that must agree across a sweep: a worker process initialises Taichi once.
PROCESS_KEYS = ("solver.arch", "solver.precision")


class SweepError(TigrainError):
    """A sweep file, its overrides or its output folder is wrong: says where and what."""


# ---------------------------------------------------------------------------------------------
# The sweep file
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: keys are flat scene keys (``"load.dF"``)."""

    path: Path
    name: str
    scene: Path
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    runs: list[tuple[str | None, dict[str, Any]]]  # (id or None, overrides)
    description: str = ""

    @property
    def swept_keys(self) -> list[str]:
        """Keys that take several values: those of the ``[[runs]]`` entries, then the grid's."""
        keys: dict[str, None] = {}
        for _, values in self.runs:
            keys.update(dict.fromkeys(values))
        keys.update(dict.fromkeys(self.grid))
        return list(keys)


def _flatten(table: Mapping[str, Any], where: str, prefix: str = "") -> dict[str, Any]:
    """``{"load": {"dF": 1}}`` and ``{"load.dF": 1}`` -> ``{"load.dF": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, where, prefix=name + "."))
        elif name in out:
            raise SweepError(f"{where}: key '{name}' is given twice")
        else:
            out[name] = value
    return out


def check_key(key: str, value: Any = None, *, allow_name: bool = False) -> None:
    """Raise :class:`SceneError` unless ``key`` names a scene key (``section.key`` or ``seed``)."""
    parts = key.split(".")
    if len(parts) == 1:
        allowed = ("name", "seed") if allow_name else ("seed",)
        if key not in allowed:
            raise SceneError(key, value, "unknown key; top-level keys are "
                             + " and ".join(allowed) + ", others are section.key (e.g. load.dF)")
        return
    section = SECTION_TYPES.get(parts[0])
    if section is None or len(parts) != 2:
        raise SceneError(key, value, "unknown key; sections: " + ", ".join(SECTION_TYPES))
    names = [f.name for f in fields(section)]
    if parts[1] not in names:
        raise SceneError(key, value, "unknown key; allowed: " + ", ".join(names))


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and check a sweep file; the scenes themselves are checked by :func:`plan`."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file '{path}' not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file '{path}' is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise SweepError(f"sweep file '{path}' is not a UTF-8 text file") from None
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        raise SweepError(f"{path}: unknown key '{unknown[0]}'; a sweep file has "
                         + ", ".join(SWEEP_KEYS)
                         + " (scene values go in [set], [grid] or [[runs]])")

    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\\0"):
        raise SweepError(f"{path}: name = {name!r}: must be a non-empty string without slashes")
    if "scene" not in data:
        raise SweepError(f"{path}: no base scene: add scene = \"path/to/scene.toml\" "
                         "(relative to the sweep file)")
    if not isinstance(data["scene"], str):
        raise SweepError(f"{path}: scene = {data['scene']!r}: must be a path (a string)")
    scene = (path.parent / data["scene"]).resolve()
    if not scene.is_file():
        raise SweepError(f"{path}: base scene '{data['scene']}' not found (looked for "
                         f"'{scene}'; the path is relative to the sweep file)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"{path}: description must be a string")

    fixed_raw = data.get("set", {})
    if not isinstance(fixed_raw, Mapping):
        raise SweepError(f"{path}: [set] must be a table of key = value")
    fixed = _flatten(fixed_raw, f"{path} [set]")
    for key, value in fixed.items():
        _checked(path, "[set]", key, value, allow_name=True)

    grid_raw = data.get("grid", {})
    if not isinstance(grid_raw, Mapping):
        raise SweepError(f"{path}: [grid] must be a table of key = [values]")
    grid = _flatten(grid_raw, f"{path} [grid]")
    for key, values in grid.items():
        _checked(path, "[grid]", key, values)
        if not isinstance(values, list) or not values:
            raise SweepError(f"{path} [grid]: '{key}' = {values!r}: must be a non-empty list "
                             "of values")
        if len({repr(v) for v in values}) != len(values):
            raise SweepError(f"{path} [grid]: '{key}' = {values!r} repeats a value")
        if key in fixed:
            raise SweepError(f"{path}: '{key}' is both fixed ([set]) and swept ([grid]); "
                             "keep one")

    runs_raw = data.get("runs", [])
    if not isinstance(runs_raw, list) or not all(isinstance(r, Mapping) for r in runs_raw):
        raise SweepError(f"{path}: runs must be a list of tables ([[runs]])")
    runs: list[tuple[str | None, dict[str, Any]]] = []
    for k, entry in enumerate(runs_raw, start=1):
        where = f"[[runs]] entry {k}"
        entry = dict(entry)
        ident = entry.pop("id", None)
        if ident is not None and (not isinstance(ident, str) or not _safe(ident)
                                  or ident != ident.strip()):
            raise SweepError(f"{path} {where}: id = {ident!r}: must be a non-empty string of "
                             "letters, digits, '.', '+' and '-'")
        values = _flatten(entry, f"{path} {where}")
        for key, value in values.items():
            _checked(path, where, key, value)
            if key in grid:
                raise SweepError(f"{path} {where}: '{key}' is also swept in [grid]; keep one")
        runs.append((ident, values))
    return Sweep(path=path, name=name, scene=scene, fixed=fixed, grid=grid, runs=runs,
                 description=description)


def _checked(path: Path, where: str, key: str, value: Any, allow_name: bool = False) -> None:
    try:
        check_key(key, value, allow_name=allow_name)
    except SceneError as exc:
        raise SweepError(f"{path} {where}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# Runs and their ids
# ---------------------------------------------------------------------------------------------

_ID_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.+-")


def _safe(text: str) -> bool:
    return bool(text) and set(text) <= _ID_CHARS


def _id_value(value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (int, float)):
        text = format(value, "g")
    elif isinstance(value, (list, tuple)):
        text = "-".join(_id_value(v) for v in value)
    else:
        text = str(value)
    return "".join(c if c in _ID_CHARS else "-" for c in text) or "-"


def run_id(values: Mapping[str, Any], ident: str | None = None) -> str:
    """The id of one run from its own swept values, in order: ``f20_dF500``.

    ``ident`` (a ``[[runs]]`` entry's ``id``) stands for that entry's values. Ids depend on
    the run alone, never on the other runs, so they stay the same when a sweep grows.
    """
    parts = [ident] if ident else []
    parts += [ID_NAMES.get(k, k.rsplit(".", 1)[-1]) + _id_value(v) for k, v in values.items()]
    return "_".join(parts) or "base"


def expand(sweep: Sweep) -> list[tuple[str, dict[str, Any]]]:
    """``(run id, swept values)`` of every run: each ``[[runs]]`` entry crossed with the grid.

    The order is the file's: entries in turn, the grid's first key varying slowest.
    Raises :class:`SweepError` when two runs get the same id.
    """
    entries = sweep.runs or [(None, {})]
    keys = list(sweep.grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*sweep.grid.values())]
    out: list[tuple[str, dict[str, Any]]] = []
    seen: dict[str, int] = {}
    for ident, values in entries:
        for point in points:
            own = dict(values) if ident is None else {}
            rid = run_id({**own, **point}, ident)
            if rid in seen:
                raise SweepError(f"{sweep.path}: two runs get the id '{rid}' (runs {seen[rid] + 1} "
                                 f"and {len(out) + 1}); give the [[runs]] entries distinct ids "
                                 "or values")
            seen[rid] = len(out)
            out.append((rid, {**values, **point}))
    return out


