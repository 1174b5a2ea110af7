"""Failure safety: stopped runs leave readable recordings, resume equals uninterrupted.

Real ``tigrain run assets/scenes/quick.toml`` subprocesses are stopped by SIGINT, SIGTERM or
SIGKILL at a seeded random moment after their first checkpoint (during loading): the
recording reads back with its stop reason (none for SIGKILL) and holds a prefix of the
uninterrupted run; ``tigrain run --resume`` then completes it into one recording, same
recording id, whose data equal the uninterrupted run's bit for bit (the reference run of
``test_determinism.py``; these runs take its set-up, the deposition and static load not
being what they are about). A full disk (a file size limit) stops a run with an error and a
readable recording that says why; unwritable outputs and invalid resumes are errors before
any simulation starts.
"""

from __future__ import annotations

import json
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from analysis.io import RecordingReadError, load_run
from recordings import bare_recording
from test_determinism import (CHECKPOINT_EVERY, CYCLES, ROOT, SCENE, SCENE_ARGS,
                              assert_same_data, check_ok, child_env, command, finish,
                              reference, reference_setups, start_run)
from tigrain.protocol.checkpoint import read_extra

#: Exit status and recorded stop reason of a run stopped by each signal.
STOPS = {
    signal.SIGINT: (130, "interrupted (KeyboardInterrupt)"),
    signal.SIGTERM: (128 + signal.SIGTERM, "terminated by SIGTERM"),
    signal.SIGKILL: (-signal.SIGKILL, None),
}


def checkpoint_of(out: Path) -> Path:
    return out.with_suffix(".ckpt.npz")


def stop_during_loading(runs: dict[int, Path], seed: int,
                        setups: Path) -> dict[int, subprocess.CompletedProcess]:
    """Start one run per signal at once (their set-up taken from ``setups``); send each its
    signal a seeded random time after the run's first checkpoint (so during loading, with
    a checkpoint to resume from)."""
    rng = random.Random(seed)
    delays = {sig: rng.uniform(0.05, 0.8) for sig in runs}
    procs = {sig: start_run(out, setups=setups) for sig, out in runs.items()}
    due: dict[int, float] = {}
    pending = set(runs)
    deadline = time.monotonic() + 300
    try:
        while pending:
            now = time.monotonic()
            assert now < deadline, "no checkpoint within 300 s"
            for sig in sorted(pending):
                if procs[sig].poll() is not None:
                    done = finish(procs[sig])
                    pytest.fail(f"the {signal.Signals(sig).name} run ended before its signal "
                                f"(status {done.returncode}):\n{done.stderr[-3000:]}")
                if sig not in due and checkpoint_of(runs[sig]).exists():
                    due[sig] = now + delays[sig]
                if sig in due and due[sig] <= now:
                    procs[sig].send_signal(sig)
                    pending.discard(sig)
            time.sleep(0.01)
        return {sig: finish(proc) for sig, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def resume(out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(command("run", "--resume", str(out), "--no-progress"), cwd=ROOT,
                          env=child_env(), capture_output=True, text=True, timeout=300)


def assert_prefix_of(stopped, full) -> None:
    """Every cycle and sample of ``stopped`` is the uninterrupted run's, in order."""
    for a, b in ((stopped.cycle_settlement, full.cycle_settlement),
                 (stopped.settlement, full.settlement), (stopped.force, full.force)):
        n = len(a[0])
        assert 0 < n <= len(b[0])
        np.testing.assert_array_equal(a[0], b[0][:n])
        np.testing.assert_array_equal(a[1], b[1][:n])


def check_resumed(out: Path, stopped, full) -> None:
    """Resume ``out`` (the recording ``stopped`` read back) and compare with ``full``."""
    from tigrain.protocol.checkpoint import read_extra

    at_cycle = read_extra(checkpoint_of(out))[0]["cycles_done"]
    done = resume(out)
    check_ok(done)
    resumed = load_run(out)
    # the provenance names each process that wrote a part, the resuming one last
    prov, before = resumed.provenance, stopped.provenance
    assert prov["resumes"] == before["resumes"] + 1
    from_cycle = list(prov["processes.from_cycle"])
    assert from_cycle[0] == 0 and from_cycle[-1] == at_cycle and from_cycle == sorted(from_cycle)
    assert list(prov["processes.git_commit"]) == [prov["git_commit"]] * (prov["resumes"] + 1)
    assert "; resumed " in done.stdout
    assert resumed.recording_id == stopped.recording_id
    assert resumed.properties["recording.start_time"] == stopped.properties["recording.start_time"]
    assert resumed.ok and resumed.stop_reason == "completed" and not resumed.truncated
    assert_same_data(full, resumed, resumed=True, setup_shared=True)
    assert any(e.text.startswith("loading resumed") for e in resumed.log())
    assert not checkpoint_of(out).exists()


def kill_resumed_after_its_next_checkpoint(out: Path) -> int | None:
    """Resume ``out`` and SIGKILL it once it wrote a checkpoint of its own; return that
    checkpoint's cycle (None when the run completed first: no checkpoint was left to write)."""
    from tigrain.protocol.checkpoint import read_extra

    def cycles_done() -> int:
        return read_extra(checkpoint_of(out))[0]["cycles_done"]

    first = cycles_done()
    proc = subprocess.Popen(command("run", "--resume", str(out), "--no-progress"), cwd=ROOT,
                            env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 300
        while proc.poll() is None and cycles_done() == first:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        if proc.poll() is not None:
            check_ok(finish(proc))
            return None
        proc.kill()
        assert finish(proc).returncode == -signal.SIGKILL
        return cycles_done()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


#: what each stopped run printed on stderr (the ``stopped`` fixture's runs)
STDERR: dict[int, str] = {}


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> dict[int, Path]:
    """Runs stopped by SIGINT, SIGTERM and SIGKILL during loading (run at the same time);
    their recordings and checkpoints, left as the stops left them (tests work on copies)."""
    setups = reference_setups(tmp_path_factory)
    folder = tmp_path_factory.mktemp("stopped")
    runs = {sig: folder / f"{signal.Signals(sig).name}.rrd" for sig in STOPS}
    results = stop_during_loading(runs, seed=7, setups=setups)
    for sig, done in results.items():
        assert done.returncode == STOPS[sig][0], (signal.Signals(sig).name, done.stderr[-2000:])
        STDERR[sig] = done.stderr
    for out in runs.values():  # each took the reference run's set-up
        assert any(e.text.startswith("set-up shared") for e in load_run(out).log()), out
    return runs


@pytest.fixture(scope="module")
def killed(stopped) -> Path:
    return stopped[signal.SIGKILL]


def copy_run(src: Path, folder: Path, name: str = "run") -> Path:
    out = folder / f"{name}.rrd"
    shutil.copyfile(src, out)
    if checkpoint_of(src).exists():
        shutil.copyfile(checkpoint_of(src), checkpoint_of(out))
    return out


# ------------------------------------------------------------------------- stop and resume


def test_sigkill_leaves_a_readable_prefix_and_resumes_twice_to_the_result(killed,
                                                                          tmp_path_factory,
                                                                          tmp_path):
    full = load_run(reference(tmp_path_factory))
    out = copy_run(killed, tmp_path)
    stopped = load_run(out)
    assert stopped.stop_reason is None and not stopped.ok
    assert stopped.scene == full.scene
    assert len(stopped.cycle_settlement[0]) >= CHECKPOINT_EVERY
    assert len(stopped.cycle_settlement[0]) < CYCLES
    assert_prefix_of(stopped, full)
    # a resumed run killed in turn (after a checkpoint of its own) resumes as well
    cycle = kill_resumed_after_its_next_checkpoint(out)
    if cycle is not None:
        again = load_run(out)
        assert again.recording_id == stopped.recording_id and again.stop_reason is None
        assert len(again.cycle_settlement[0]) >= cycle
        assert_prefix_of(again, full)
        check_resumed(out, again, full)
    else:
        again = load_run(out)
        assert again.ok and again.recording_id == stopped.recording_id
        assert_same_data(full, again, resumed=True, setup_shared=True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_closes_with_its_reason(sig, stopped, tmp_path_factory):
    full = load_run(reference(tmp_path_factory))
    stopped_run = load_run(stopped[sig])
    assert stopped_run.stop_reason == STOPS[sig][1]
    assert not stopped_run.ok and not stopped_run.truncated
    assert_prefix_of(stopped_run, full)
    assert checkpoint_of(stopped[sig]).exists()  # kept for --resume
    if sig == signal.SIGINT:  # Ctrl-C says where the run stopped and how to go on
        cycle = read_extra(checkpoint_of(stopped[sig]))[0]["cycles_done"]
        assert (f"the last checkpoint holds cycle {cycle}" in STDERR[sig]
                and f"continue with: tigrain run --resume {stopped[sig]}" in STDERR[sig])


def test_sigterm_stopped_run_resumes_to_the_uninterrupted_result(stopped, tmp_path_factory,
                                                                 tmp_path):
    """The closed recording (reason and all) is cut back to the checkpoint and continued.
    (SIGINT closes the recording the same way.)"""
    full = load_run(reference(tmp_path_factory))
    out = copy_run(stopped[signal.SIGTERM], tmp_path)
    check_resumed(out, load_run(out), full)
    # the completed file got Rerun's footer (index) back
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


# ------------------------------------------------------------------------------ bad resumes


def cli(capsys, *args: str) -> tuple[int, str]:
    from apps.cli import main

    code = main(list(args))
    return code, capsys.readouterr().err


def test_resume_refuses_what_it_cannot_continue(killed, tmp_path_factory, tmp_path, capsys):
    """Each refusal names the problem, before any simulation, and changes no file."""
    complete = copy_run(reference(tmp_path_factory), tmp_path, "complete")
    code, err = cli(capsys, "run", "--resume", str(complete))
    assert code == 2 and "there is no checkpoint" in err and "without --resume" in err

    code, err = cli(capsys, "run", "--resume", str(tmp_path / "absent.rrd"))
    assert code == 2 and "no such recording" in err

    # a checkpoint beside a recording it was not written for
    other = copy_run(reference(tmp_path_factory), tmp_path, "other")
    shutil.copyfile(checkpoint_of(killed), checkpoint_of(other))
    before = other.read_bytes()
    code, err = cli(capsys, "run", "--resume", str(other))
    assert code == 2 and "does not belong to this recording" in err
    assert other.read_bytes() == before

    # a recording cut shorter than the checkpoint's length
    short = copy_run(killed, tmp_path, "short")
    short.write_bytes(short.read_bytes()[:1000])
    code, err = cli(capsys, "run", "--resume", str(short))
    assert code == 2 and "fewer than" in err

    # an unreadable checkpoint
    garbled = copy_run(killed, tmp_path, "garbled")
    checkpoint_of(garbled).write_bytes(b"not a checkpoint")
    code, err = cli(capsys, "run", "--resume", str(garbled))
    assert code == 2 and "is not readable" in err

    # arguments that the checkpoint decides
    out = copy_run(killed, tmp_path)
    for extra, named in (((SCENE,), "a scene file"), (("--set", "load.dF=1"), "--set"),
                         (("--cycles", "3"), "--cycles"), (("-o", "x.rrd"), "-o/--out")):
        code, err = cli(capsys, "run", "--resume", str(out), *extra)
        assert code == 2 and named in err and "from the checkpoint" in err
    assert out.read_bytes() == killed.read_bytes()


def rewrite_checkpoint(path: Path, **changes) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["extra"].update(changes)
    arrays["meta"] = np.array(json.dumps(meta))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def test_resume_refuses_another_schema_version(killed, tmp_path, capsys):
    out = copy_run(killed, tmp_path)
    rewrite_checkpoint(checkpoint_of(out), schema_version=999, tigrain_version="9.9")
    code, err = cli(capsys, "run", "--resume", str(out))
    assert code == 2
    assert "schema version 999" in err and "tigrain 9.9" in err and "release that started it" in err


def test_recording_without_schema_version_refused(tmp_path):
    """(An unknown schema version is covered in test_recorder.py.)"""
    path = bare_recording(tmp_path / "bare.rrd")
    with pytest.raises(RecordingReadError, match="no schema_version property"):
        load_run(path)


# ----------------------------------------------------------------------------- output paths


def test_unwritable_output_is_an_error_before_the_simulation(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.rrd").mkdir()
    cases = [(tmp_path / "afile" / "run.rrd", "cannot create folder"),
             (tmp_path / "folder.rrd", "is a directory"),
             (tmp_path / "run.txt", "must end in .rrd")]
    code = textwrap.dedent("""
        import sys
        from apps.cli import main
        from tigrain import runtime
        for out in sys.argv[2:]:
            code = main(["run", sys.argv[1], "-o", out, "--no-progress"])
            print(code, runtime.initialised(), flush=True)
    """)
    done = subprocess.run([sys.executable, "-c", code, SCENE, *(str(c[0]) for c in cases)],
                          cwd=ROOT, env=child_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    results = [line for line in done.stdout.splitlines() if not line.startswith("[Taichi]")]
    assert results == ["2 False"] * len(cases)  # refused, and Taichi never initialised
    for path, message in cases:
        assert message in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "folder.rrd"]


def test_full_disk_stops_cleanly_and_resume_completes(tmp_path_factory, tmp_path):
    """A file size limit (SIGXFSZ ignored, so writes fail with EFBIG) hit during loading,
    halfway through the cycle after a checkpoint: the file is cut back to a flush boundary
    after that checkpoint, with room to say why the run stopped.

    The limit is set by the run itself, once its checkpoint of cycle 2 is written: the byte
    offsets of a recording depend on the wall clock (series are flushed at least every
    second), so another run's offsets do not say where this one's checkpoint ends."""
    full = load_run(reference(tmp_path_factory))
    room = reference(tmp_path_factory).stat().st_size // (2 * CYCLES)  # about half a cycle
    out = tmp_path / "run.rrd"
    code = textwrap.dedent("""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        room = int(sys.argv[1])
        from tigrain.protocol.simulation import Simulation
        save = Simulation.save_checkpoint

        def limited(self, path, meta, arrays):
            save(self, path, meta, arrays)
            if meta["cycles_done"] == 2:  # the recording may grow by `room` bytes from here
                limit = meta["recording"]["bytes"] + room
                resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
                print("limit", limit, flush=True)

        Simulation.save_checkpoint = limited
        from apps.cli import main
        sys.exit(main(sys.argv[2:]))
    """)
    args = ["run", SCENE, "-o", str(out), "--no-progress", *SCENE_ARGS,
            "--setups", str(reference_setups(tmp_path_factory))]
    done = subprocess.run([sys.executable, "-c", code, str(room), *args], cwd=ROOT,
                          env=child_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr[-3000:]
    assert "cannot write recording" in done.stderr and "File too large" in done.stderr
    limit = int(done.stdout.split("limit")[-1].split()[0])
    assert out.stat().st_size <= limit
    stopped = load_run(out)
    assert not stopped.truncated and not stopped.ok
    assert stopped.stop_reason.startswith("error: RecordingError: cannot write the recording")
    assert len(stopped.cycle_settlement[0]) >= 2
    assert_prefix_of(stopped, full)
    # with room again, the run continues from its last checkpoint
    check_resumed(out, stopped, full)


# ------------------------------------------------------------------------- the recorder alone


def test_recorder_cuts_back_unpinned_flushes_to_say_why_it_stopped(tmp_path):
    """A file size limit 100 bytes after the fourth flush: no room there for the stop
    reason, so the recorder cuts the file back to the flush before and says why there; it
    never cuts below a pinned flush."""
    code = textwrap.dedent("""
        import pathlib, resource, signal, sys
        import numpy as np
        from tigrain.errors import RecordingError
        from tigrain.io.recorder import Recorder
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        path, pin = pathlib.Path(sys.argv[1]), int(sys.argv[2])
        rec = Recorder(path, scene={"name": "r"}, scene_toml="", version="0", schema_version=1)
        sizes = []
        try:
            for k in range(6):
                t = k + np.arange(2000) * 1e-4
                rec.log_series(t, {"/sleeper/settlement": t})
                sizes.append(rec.flush(pin=(k == pin)))
                if k == 3:  # from here on the file may grow by 100 bytes only
                    resource.setrlimit(resource.RLIMIT_FSIZE, (sizes[-1] + 100,) * 2)
            rec.close()
        except RecordingError as exc:
            print(str(exc), file=sys.stderr)
        print(min(b - a for a, b in zip(sizes, sizes[1:])), len(sizes))
    """)

    def record(name: str, pin: int = -1) -> tuple[int, int, str]:
        done = subprocess.run([sys.executable, "-c", code, str(tmp_path / name), str(pin)],
                              cwd=ROOT, env=child_env(), capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr[-3000:]
        smallest, n = (int(v) for v in done.stdout.split()[-2:])
        return smallest, n, done.stderr

    smallest, n, said = record("cut.rrd")
    assert smallest > 10_000  # each flush holds far more than the stop reason
    assert n == 4 and "says why it stopped" in said and "up to t = 2.1999 s" in said
    run = load_run(tmp_path / "cut.rrd")
    assert not run.ok and not run.truncated
    assert run.stop_reason == "error: RecordingError: cannot write the recording (File too large)"
    times, values = run.settlement
    np.testing.assert_array_equal(values, np.concatenate([k + np.arange(2000) * 1e-4 for k in range(3)]))
    # the same limit with the fourth flush pinned (a checkpoint refers to it): nothing of it
    # is given up, so there is no room to say why
    _, n, said = record("pinned.rrd", pin=3)
    assert n == 4 and "no room was left to write why it stopped" in said
    run = load_run(tmp_path / "pinned.rrd")
    assert run.stop_reason is None and not run.truncated
    assert len(run.settlement[0]) == 4 * 2000


def test_recorder_continues_a_file_at_its_flush_lengths(tmp_path):
    """Cut back to a flush length and appended to, twice: one recording, exact lengths."""
    from tigrain.io.recorder import Recorder

    path = tmp_path / "r.rrd"
    kw = dict(scene={"name": "r"}, scene_toml="", version="0", schema_version=1)
    t = np.arange(10) * 1e-3
    rec = Recorder(path, **kw)
    rec.log_series(t, {"/sleeper/settlement": t})
    kept = rec.flush()
    assert kept == path.stat().st_size
    rec.log_series(t + 1.0, {"/sleeper/settlement": -t})  # after the "checkpoint": dropped
    rec.close("interrupted", ok=False)
    for k in (1, 2):
        rec = Recorder(path, recording_id=rec.recording_id, append_after=kept, **kw)
        rec.log_series(t + 0.01 * k, {"/sleeper/settlement": t + 0.01 * k})
        kept = rec.flush()
        assert kept == path.stat().st_size
        rec.log_series(t + 1.0, {"/sleeper/settlement": -t})
        rec.flush()  # then killed: no close
    rec = Recorder(path, recording_id=rec.recording_id, append_after=kept, **kw)
    rec.log_cycles(np.array([1, 2]), {"/cycles/settlement": np.array([1.0, 2.0])})
    rec.close()
    run = load_run(path)
    assert run.ok and run.stop_reason == "completed" and not run.truncated
    assert run.recording_id == rec.recording_id
    times, values = run.settlement
    np.testing.assert_allclose(values, np.arange(30) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(times, np.arange(30) * 1e-3, rtol=0, atol=1e-9)
    assert run.cycle_settlement[0].tolist() == [1, 2]


def test_a_continued_recording_draws_its_frames_as_one_written_in_one_go(tmp_path):
    """With ``drawn=True`` the colour range (residual displacement) goes on from the state a
    checkpoint keeps (``Recorder.state``): the continued file's drawn layers equal those of
    the file written by one recorder, bit for bit."""
    from benchmarks.drawn_layers import drawn_components
    from tigrain.io.recorder import Recorder

    rng = np.random.default_rng(5)
    square = np.array([[[-1, -1], [1, -1], [1, 1], [-1, 1]]] * 3, dtype=float) * 1e-3
    pos = rng.uniform(0.002, 0.008, size=(8, 3, 2))
    value = rng.normal(0.0, 1e-4, size=(8, 3)) * np.arange(1, 9)[:, None]  # a widening range
    kw = dict(scene={"name": "r"}, scene_toml="", version="0", schema_version=3, drawn=True)

    def frames(rec, ks):
        rec.log_geometry_static(square, np.array([4, 4, 4]), 0.01, 0.01)
        for k in ks:
            rec.log_frame(k * 0.01, pos[k], np.zeros(3), sleeper_y=9e-3, grain_value=value[k],
                          contact_pairs=np.array([[0, 1], [2, 3]]))

    whole = tmp_path / "whole.rrd"
    with Recorder(whole, **kw) as rec:
        frames(rec, range(8))
    parts = tmp_path / "parts.rrd"
    rec = Recorder(parts, **kw)
    frames(rec, range(4))
    kept, state = rec.flush(pin=True), rec.state()
    rec.close("interrupted", ok=False)
    with Recorder(parts, recording_id=rec.recording_id, append_after=kept, **kw) as rec:
        rec.restore_state(state)
        frames(rec, range(4, 8))
    a, b = drawn_components(whole), drawn_components(parts)
    assert a.keys() == b.keys() and ("/world/grains", "LineStrips2D:colors") in a
    for key in a:
        assert a[key].equals(b[key]), key
