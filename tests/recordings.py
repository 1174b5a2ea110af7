"""Quick simulated recordings shared by ``test_analyze_app.py`` and ``test_notebooks.py``.

Each recording is made once per test session (``tigrain run`` on ``assets/scenes/quick.toml``
in a subprocess, ~15-25 s) into one folder of the session's temporary directory, and reused
by every module that asks for it with the same arguments, in whichever of pytest-xdist's
worker processes it runs (the first to ask makes it, under a file lock). Set
``TIGRAIN_TEST_RECORDINGS`` to a folder to keep them between sessions (see :func:`folder`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tigrain.locks import locked

ROOT = Path(__file__).resolve().parent.parent
SCENE = "assets/scenes/quick.toml"

#: 5 cycles, partially confined (width fraction 0.5): too short for the joint Granger
#: reading (l = 1 needs 8 cycles), so the summaries must say why it is missing.
SHORT = ("short", ("--cycles", "5"))

#: 8 cycles at one of the paper's Table 1 cases (20 Hz, dF = 0.5 kN), fully confined.
#: Seed 8: with the scene's seed 7 this 40-grain bed under 600 N keeps creeping (6.3 mm/s
#: rms after 2 s of static load, the paper's sliding law; seeds 8 and 9 settle in 0.12 and
#: 0.09 s), and these recordings are for the analysis tests, not for the static phase.
PAPER_CASE = ("paper_case", ("--cycles", "8", "--set", "seed=8", "--set", "load.frequency=20",
                             "--set", "load.dF=500", "--set", "load.F0=600",
                             "--set", "sleeper.width_fraction=1.0"))

_cache: dict[tuple[str, tuple[str, ...]], Path] = {}


def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder holding the recordings (only ``*.rrd``, their ``.args`` notes, the runs'
    printed summaries ``.out`` and ``.lock`` files go there).

    By default a folder of the session's temporary directory (under pytest-xdist the one
    that holds the workers' own, so that the workers share it). ``TIGRAIN_TEST_RECORDINGS``
    names a folder kept between sessions instead: a recording made there earlier with the
    same arguments is reused (delete the folder after changing the engine).
    """
    kept = os.environ.get("TIGRAIN_TEST_RECORDINGS")
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the session's folder; base is this worker's (popen-gwN)
    path = Path(kept) if kept else base / "quick_recordings"
    path.mkdir(parents=True, exist_ok=True)
    return path


def recording(tmp_path_factory: pytest.TempPathFactory, name: str, args: tuple[str, ...] = ()) -> Path:
    """Path of the recording ``name`` made with ``tigrain run quick.toml ARGS``, made on first use."""
    key = (name, tuple(args))
    if key in _cache and _cache[key].exists():
        return _cache[key]
    path = folder(tmp_path_factory) / f"{name}.rrd"
    with locked(path.with_suffix(".lock")):  # another worker may be making it
        make(path, args)
    _cache[key] = path
    return path


def make(path: Path, args: tuple[str, ...]) -> None:
    """Make the recording ``path`` unless it is there with the same arguments (a recording
    that must stay out of the shared folder, which the notebooks' tests read whole, is made
    with this in a folder of its own)."""
    note = path.with_suffix(".args")
    wanted = " ".join(args)
    if not (path.exists() and note.exists() and note.read_text() == wanted):
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
        cmd = [sys.executable, "-m", "apps.cli", "run", SCENE, "-o", str(path), "--no-progress", *args]
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            path.unlink(missing_ok=True)
            pytest.fail(f"`{' '.join(cmd[2:])}` failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        path.with_suffix(".out").write_text(proc.stdout)
        note.write_text(wanted)


def printed_summary(tmp_path_factory: pytest.TempPathFactory, name: str,
                    args: tuple[str, ...] = ()) -> str:
    """What ``tigrain run`` printed when it made the recording ``name`` (its summary)."""
    return recording(tmp_path_factory, name, args).with_suffix(".out").read_text()


def bare_recording(path: Path, application_id: str = "tigrain", recording_id: str = "bare") -> Path:
    """A Rerun recording with one log line and none of tigrain's properties."""
    import rerun as rr

    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    rec.save(str(path))
    rec.log("/a", rr.TextLog("hi"))
    rec.disconnect()
    return path
