"""Determinism: the same scene and seed give the same recorded data, to the bit.

The engine's scene-serial schedule runs each scene on one thread in a fixed order, so
nothing depends on timing: a run equals itself run again, run in another worker process
next to a second one, with another thread count, and as one scene of a batch. There is no
non-deterministic fast mode. Equality is checked on what the loader reads back from the
recordings: every scalar series on ``time`` and ``cycle``, the exact poses, the drawn
outlines, the sleeper, the contact network, the openings and the scene.

The helpers here (one uninterrupted reference run per session, ``tigrain run`` in a
subprocess, the comparison) are shared with ``test_failure_safety.py``. The reference run
also stores its set-up in a session folder (``tigrain run --setups``): the stopped runs of
``test_failure_safety.py``, which are about what happens after it, take it from there; the
runs here make their own.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.io import Run, load_run

ROOT = Path(__file__).resolve().parents[1]
SCENE = "assets/scenes/quick.toml"

#: Load cycles of every run here, and the checkpoint interval (record.checkpoint_cycles).
CYCLES = 6
CHECKPOINT_EVERY = 1
SCENE_ARGS = ("--cycles", str(CYCLES), "--set", f"record.checkpoint_cycles={CHECKPOINT_EVERY}")

_reference: dict[str, Path] = {}


def command(*args: str) -> list[str]:
    """``tigrain ARGS`` as a command line of this interpreter."""
    return [sys.executable, "-m", "apps.cli", *args]


def child_env(**extra: str) -> dict[str, str]:
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", **extra)


def start_run(out: Path, *args: str, env: dict | None = None,
              setups: Path | None = None) -> subprocess.Popen:
    """Start ``tigrain run quick.toml -o OUT`` with the cycles and checkpoints of this file
    (with ``setups``, the set-up is taken from that folder, or stored there)."""
    if setups is not None:
        args = (*args, "--setups", str(setups))
    cmd = command("run", SCENE, "-o", str(out), "--no-progress", *SCENE_ARGS, *args)
    return subprocess.Popen(cmd, cwd=ROOT, env=env or child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 300) -> subprocess.CompletedProcess:
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def check_ok(done: subprocess.CompletedProcess) -> None:
    assert done.returncode == 0, (f"`{' '.join(done.args[2:])}` failed ({done.returncode}):\n"
                                  f"{done.stdout[-2000:]}\n{done.stderr[-3000:]}")


def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted run (alone, one process), made once per session; it stores its
    set-up in :func:`reference_setups`."""
    if "alone" not in _reference or not _reference["alone"].exists():
        folder = tmp_path_factory.mktemp("reference")
        out = folder / "alone.rrd"
        check_ok(finish(start_run(out, setups=folder / "setups")))
        _reference["alone"] = out
    return _reference["alone"]


def reference_setups(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder holding the reference run's set-up (``tigrain run --setups``)."""
    return reference(tmp_path_factory).parent / "setups"


# -------------------------------------------------------------------------------- comparison

#: Entities whose values depend on the wall clock or the process, not on the simulation.
NOT_COMPARED_PROPERTIES = ("wall_time_s", "stop_reason", "ok")


def recorded_data(run: Run) -> dict[str, object]:
    """Everything a run recorded that the simulation determines, keyed by what it is."""
    data: dict[str, object] = {}
    for entity in run.entities():
        for timeline in run.timelines(entity):
            if timeline == "time":
                try:
                    data[f"{entity} @ time"] = run.series(entity)
                except KeyError:
                    pass  # not a scalar entity
            elif timeline == "cycle":
                data[f"{entity} @ cycle"] = run.cycle_series(entity)
    data["grain frames"] = run.grain_frames()
    data["grain contact counts"] = run.grain_contact_counts()
    data["sleeper frames"] = run.sleeper_frames()
    data["openings"] = run.openings()
    t, strips = run.drawn_grain_outlines()
    data["drawn outlines"] = (t, [np.concatenate(f) if f else np.zeros((0, 2)) for f in strips])
    t, segments = run.contact_frames()
    data["contact network"] = (t, segments)
    data["contact pairs"] = run.contact_pairs()
    data["scene"] = run.scene
    data["scene toml"] = run.scene_toml
    data["properties"] = {k: v for k, v in run.summary.items() if k not in NOT_COMPARED_PROPERTIES}
    data["shapes"] = run.grain_shapes()
    data["geometry"] = run.geometry()
    data["log"] = [(e.t, e.level, e.text) for e in run.log()]
    return data


def _equal(x, y) -> bool:
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if isinstance(x, (tuple, list)):
        return isinstance(y, (tuple, list)) and len(x) == len(y) and all(map(_equal, x, y))
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        return x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
    return x == y


def assert_same_data(a: Run, b: Run, *, resumed: bool = False,
                     setup_shared: bool = False) -> None:
    """``a`` and ``b`` recorded the same data, bit for bit; with ``resumed``, ``b``'s log
    may have its extra "loading resumed" lines; with ``setup_shared``, it has the one
    "set-up shared" line of a run that took its set-up from a folder."""
    da, db = recorded_data(a), recorded_data(b)
    if resumed:
        db["log"] = [e for e in db["log"] if not e[2].startswith("loading resumed")]
    if setup_shared:
        shared = [e for e in db["log"] if e[2].startswith("set-up shared")]
        assert len(shared) == 1, shared
        db["log"] = [e for e in db["log"] if e not in shared]
    assert da.keys() == db.keys(), set(da) ^ set(db)
    differ = [k for k in da if not _equal(da[k], db[k])]
    assert not differ, f"{a.path} and {b.path} differ in {differ}"
    assert len(da["/cycles/settlement @ cycle"][0]) > 0


# ------------------------------------------------------------------------------------ tests


def test_same_seed_same_data_in_one_or_two_concurrent_processes(tmp_path_factory, tmp_path):
    """Run alone, then twice at once in two worker processes (one allowed two threads)."""
    alone = load_run(reference(tmp_path_factory))
    procs = [start_run(tmp_path / "worker1.rrd"),
             start_run(tmp_path / "worker2.rrd", env=child_env(TIGRAIN_THREADS="2"))]
    for proc in procs:
        check_ok(finish(proc))
    workers = [load_run(tmp_path / f"worker{k}.rrd") for k in (1, 2)]
    assert alone.ok and all(w.ok for w in workers)
    assert len({alone.recording_id, *(w.recording_id for w in workers)}) == 3  # unique ids
    n, _ = alone.cycle_settlement
    assert n.tolist() == list(range(1, CYCLES + 1))
    for w in workers:
        assert_same_data(alone, w)
    assert not list(tmp_path.glob("*.ckpt.npz"))  # completed runs leave no checkpoint


def test_scene_in_a_batch_records_what_it_records_alone(tmp_path_factory, tmp_path):
    """Two scenes of one Simulation, each recorded: the first equals the reference run."""
    from tigrain import SCHEMA_VERSION, __version__
    from tigrain.io.recorder import Recorder
    from tigrain.run import Fanout, RecordingObserver, set_setup_properties
    from tigrain.scene import load_scene, scene_to_flat, scene_to_toml
    from tigrain.protocol.simulation import Simulation

    alone = load_run(reference(tmp_path_factory))
    overrides = [f"load.cycles={CYCLES}", f"record.checkpoint_cycles={CHECKPOINT_EVERY}"]
    a = load_scene(ROOT / SCENE, overrides)
    b = load_scene(ROOT / SCENE, overrides + ["seed=8", "load.dF=120.0"])
    sim = Simulation([a, b])
    recorders, observers = [], []
    for s, sc in enumerate((a, b)):
        rec = Recorder(tmp_path / f"batch{s}.rrd", scene=scene_to_flat(sc),
                       scene_toml=scene_to_toml(sc), version=__version__,
                       schema_version=SCHEMA_VERSION)
        recorders.append(rec)
        observers.append(RecordingObserver(rec, sim, s))
    sim.observer = Fanout(*observers)
    sim.setup()
    sim.load_cycles(CYCLES)
    for s, (obs, rec) in enumerate(zip(observers, recorders)):
        obs.close()
        st = sim.states[s]
        set_setup_properties(rec, st.equilibrium, st.deposition, st.static)
        rec.close()
    first, second = load_run(tmp_path / "batch0.rrd"), load_run(tmp_path / "batch1.rrd")
    assert_same_data(alone, first)
    # the neighbour in the batch is another run
    assert not np.array_equal(first.cycle_settlement[1], second.cycle_settlement[1])
