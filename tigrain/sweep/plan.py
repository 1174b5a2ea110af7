"""The plan of a sweep: every run's validated scene, and what its output folder already holds.

:func:`plan` builds and validates every run's scene (base scene < ``[set]`` < the
``[[runs]]`` entry < the grid point < the command line's ``--set`` < ``--cycles``) and
reads what is already in the output folder, before anything runs. A run is *finished* when
its recording exists, closed normally and holds the scene the sweep asks for; anything
else (missing, interrupted, failed, other values) runs again.

The recordings are read back through a :class:`Reader`: the functions that the
``tigrain sweep`` command takes from ``analysis.readings`` (this package does not import
the analysis package; a library user passes the same).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import SceneError
from ..scene import Scene, load_scene, parse_override, scene_to_flat
from .spec import PROCESS_KEYS, Sweep, SweepError, check_key, expand

__all__ = ["Reader", "RunSpec", "plan", "check_recording"]


@dataclass(frozen=True)
class Reader:
    """How a sweep reads its recordings back (module-level functions: a Dask worker gets
    them by reference).

    ``static(path)``: the recording's ``{"ok": bool, "stop_reason": str | None, "scene":
    {flat scene keys}}``, from its static part; raises on a file it cannot read.
    ``readings(path)``: the table readings of a finished recording (the keys of
    :data:`tigrain.sweep.table.SUMMARY_COLUMNS` and
    :data:`~tigrain.sweep.table.PROVENANCE_COLUMNS`, ``setup_damped``, ``wall_time_s``,
    and ``readings_error`` when the fits failed); raises on a file it cannot read.
    """

    static: Callable[[Path], Mapping[str, Any]]
    readings: Callable[[Path], dict[str, Any]]


@dataclass(frozen=True)
class RunSpec:
    """One planned run: its id, swept values, the validated scene and where it goes.

    ``params`` holds the resolved value of every key the sweep varies (also of a key this
    run's ``[[runs]]`` entry leaves at the base scene's value).
    """

    run_id: str
    params: dict[str, Any]
    scene: Scene
    path: Path  # recording
    log: Path  # progress lines and, for a failed run, the traceback
    state: str = "new"  # "new", "finished", or why it runs again
    #: readings of a finished recording (:func:`readings`), None otherwise
    values: dict[str, Any] | None = dataclasses.field(default=None, compare=False, repr=False)

    @property
    def finished(self) -> bool:
        return self.state == "finished"


def plan(sweep: Sweep, out: str | os.PathLike[str], overrides: Sequence[str] = (),
         cycles: int | None = None, reader: Reader | None = None) -> list[RunSpec]:
    """Every run of the sweep with its validated scene, before anything runs.

    ``overrides`` (``"key=value"``, the command line's ``--set``) and ``cycles`` apply to
    every run; they may not name a swept key. With a ``reader``, each run's recording in
    ``out`` is read: :attr:`RunSpec.state` is ``"finished"`` when it can be skipped.
    Raises :class:`SweepError` naming the run and the key of the first invalid scene.
    """
    cli: dict[str, Any] = {}
    for text in overrides:
        try:
            key, value = parse_override(text)
            check_key(key, value, allow_name=True)
        except SceneError as exc:
            raise SweepError(f"--set {text}: {exc}") from None
        cli[key] = value
    if cycles is not None:
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 0:
            raise SweepError(f"--cycles {cycles}: must be a whole number >= 0")
        cli["load.cycles"] = cycles
    swept = sweep.swept_keys
    for key in cli:
        if key in swept:
            option = "--cycles" if key == "load.cycles" and cycles is not None else f"--set {key}"
            raise SweepError(f"{option}: '{key}' is swept by {sweep.path}; an override of every "
                             "run would make them the same")

    out = Path(out)
    try:  # the base scene alone first: its own mistakes are not a run's
        base = load_scene(sweep.scene)
    except SceneError as exc:
        raise SweepError(f"base scene {sweep.scene} of {sweep.path}: {exc}") from None
    base_name = str(cli.get("name", sweep.fixed.get("name", base.name)))
    specs: list[RunSpec] = []
    for rid, values in expand(sweep):
        changes = {**sweep.fixed, **values, **cli, "name": f"{base_name}_{rid}"}
        try:
            scene = load_scene(sweep.scene, changes)
        except SceneError as exc:
            raise SweepError(f"run '{rid}' of {sweep.path}: {exc}") from None
        flat = scene_to_flat(scene)  # every swept key's resolved value, even where not set
        specs.append(RunSpec(run_id=rid, params={k: flat.get(k) for k in swept}, scene=scene,
                             path=out / f"{rid}.rrd", log=out / f"{rid}.log"))
    for key in PROCESS_KEYS:
        seen = {scene_to_flat(s.scene)[key] for s in specs}
        if len(seen) > 1:
            raise SweepError(f"{sweep.path}: '{key}' takes the values {sorted(seen)}; a sweep "
                             "runs one setting (a worker process initialises Taichi once)")
    if reader is not None:
        checked = []
        for s in specs:
            state, values = check_recording(s, reader)
            checked.append(dataclasses.replace(s, state=state, values=values))
        specs = checked
    return specs


def check_recording(spec: RunSpec, reader: Reader):
    """``(state, readings)``: ``"finished"`` and the recording's table readings when ``spec``
    need not run again.

    Otherwise ``state`` says why it runs (``"new"``, ``"not finished before ..."`` for an
    interrupted, killed or failed run, ``"made with other values ..."``, ``"unreadable
    recording ..."``) and the readings are None.
    """
    return recording_state(spec.path, spec.scene, reader)


def recording_state(path: Path, scene: Scene, reader: Reader):
    """:func:`check_recording` of the recording at ``path`` for ``scene``."""
    if not path.exists():
        return "new", None
    try:  # the static part decides; only a finished run is read whole (for its readings)
        facts = reader.static(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rerun
        return f"unreadable recording ({type(exc).__name__}: {exc})", None
    if not facts["ok"]:
        reason = facts["stop_reason"] or "never closed (killed?)"
        return f"not finished before ({reason})", None
    recorded = facts["scene"]
    asked = scene_to_flat(scene)
    defaults = scene_to_flat(Scene())
    # A key the recording lacks was added to tigrain after it was made: at its default the
    # run is the same one (defaults keep the earlier behaviour), so only other values count.
    differ = [k for k in sorted(set(asked) | set(recorded))
              if asked.get(k) != recorded.get(k)
              and not (k not in recorded and k in defaults and asked.get(k) == defaults[k])]
    if differ:
        k = differ[0]
        more = f" and {len(differ) - 1} more" if len(differ) > 1 else ""
        return (f"made with other values ({k}: {recorded.get(k)!r} recorded, "
                f"{asked.get(k)!r} asked{more})"), None
    try:
        return "finished", reader.readings(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rerun
        return f"unreadable recording ({type(exc).__name__}: {exc})", None
