"""Write-then-read round trips of the recording contract (synthetic arrays, no engine).

The recorder (``tigrain.io.recorder``) writes; the reader (``analysis.io``) reads back. Values on
the contract entities must survive exactly (float64), times to the nanosecond Rerun stores.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import tigrain
from analysis.io import RecordingReadError, load_run, load_runs
from recordings import bare_recording
from tigrain.errors import RecordingError
from tigrain.io.schema import ENTITY_DOCS
from tigrain.io.recorder import Recorder
from tigrain.io.stop import StopSignal, install_stop_handlers
from tigrain.io.rrd import check_output_path
from tigrain.io.style import grain_outlines_world, make_blueprint, save_blueprint

N_GRAINS = 12
SCENE = {
    "name": "synthetic",
    "seed": 7,
    "grains.count": N_GRAINS,
    "load.frequency": 30.0,
    "load.F0": 1.5e3,
    "load.dF": 5.0e2,
    "contact.friction": True,
    "sampling.scalar_rate": 3000.0,
    "sampling.frame_rate": 120.0,
    "grains.radius_range": [0.004, 0.006],
    "grains.single": [0.5],
    "grains.ids": [1, 2, 3],
    "output.label": None,
}
SCENE_TOML = '# resolved scene\nname = "synthetic"\nseed = 7\n[grains]\ncount = 12\n'


def polygon_shapes(n: int, rng: np.random.Generator, vmax: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Random convex polygons (centroid near origin), padded to ``vmax`` vertices with junk."""
    nverts = rng.integers(3, vmax + 1, size=n)
    verts = np.full((n, vmax, 2), 99.0)  # padding must never be used
    for i, k in enumerate(nverts):
        a = np.sort(rng.uniform(0, 2 * np.pi, k))
        r = rng.uniform(0.004, 0.006)
        verts[i, :k] = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    return verts, nverts


def write_run(path: Path, *, schema_version: int = tigrain.SCHEMA_VERSION, n_frames: int = 6, seed: int = 0,
              footer: bool = True, drawn: bool = False) -> dict:
    """Write a synthetic run covering every contract entity; return what was logged.
    ``footer=False``: closed without the rewrite (compaction and footer) of a completed run;
    ``drawn=True``: with the drawn layers in the file."""
    rng = np.random.default_rng(seed)
    verts, nverts = polygon_shapes(N_GRAINS, rng)
    frames_t = np.linspace(-0.02, 0.05, n_frames)
    pos = rng.uniform(0.0, 0.1, size=(n_frames, N_GRAINS, 2))
    ang = rng.uniform(-np.pi, np.pi, size=(n_frames, N_GRAINS))
    value = rng.uniform(0.0, 1e-4, size=(n_frames, N_GRAINS))
    sleeper_y = 0.12 - rng.uniform(0, 1e-4, size=n_frames)
    # each frame's contacts: an owner grain, and a grain or a boundary (N + k)
    pairs = [np.stack([rng.integers(0, N_GRAINS, m), rng.integers(0, N_GRAINS + 4, m)], axis=1)
             for m in rng.integers(0, 12, size=n_frames)]
    count = np.stack([np.bincount(p[p < N_GRAINS], minlength=N_GRAINS) for p in pairs])
    contacts = []
    for k, p in enumerate(pairs):
        g = p[p[:, 1] < N_GRAINS]
        contacts.append(np.stack([pos[k][g[:, 0]], pos[k][g[:, 1]]], axis=1))
    t = np.arange(-60, 240) / 3000.0 + rng.uniform(-1e-7, 1e-7, 300)
    series = {
        "/sleeper/settlement": rng.standard_normal(300) * 1e-5,
        "/sleeper/force": 1500.0 + 500.0 * np.sin(2 * np.pi * 30.0 * t),
        "/sleeper/acceleration": rng.standard_normal(300),
        "/sleeper/velocity": rng.standard_normal(300) * 1e-3,
        "/contacts/count": rng.integers(10, 30, 300).astype(float),
        "/contacts/boundary_count": rng.integers(0, 10, 300).astype(float),
        "/contacts/permanent": rng.integers(0, 10, 300).astype(float),
        "/energy/kinetic": rng.uniform(0, 1, 300),
    }
    cycles_n = np.arange(1, 5)
    cycles = {
        "/cycles/settlement": rng.uniform(0, 1e-4, 4),
        "/cycles/permanent_contacts": rng.uniform(0, 20, 4),
        "/cycles/peak_acceleration": rng.uniform(0, 3, 4),
    }
    open_t = np.array([0.010, 0.010, 0.020, 0.005, 0.020])
    open_pos = rng.uniform(0, 0.1, size=(5, 2))
    open_pairs = np.array([[0, 1], [2, N_GRAINS], [3, 4], [5, N_GRAINS + 3], [6, 7]])
    field = rng.uniform(0, 6, size=(4, 5))

    with Recorder(path, scene=SCENE, scene_toml=SCENE_TOML, version=tigrain.__version__, schema_version=schema_version,
                  drawn=drawn) as rec:
        rec.log_text("deposition started", t=-0.02)
        rec.log_geometry_static(verts, nverts, 0.1, 0.15, sleeper_width=0.05, sleeper_height=0.01)
        for k in range(n_frames):
            rec.log_frame(
                frames_t[k], pos[k], ang[k], sleeper_y=sleeper_y[k], grain_value=value[k],
                contact_pairs=pairs[k],
            )
        for lo, hi in ((0, 100), (100, 220), (220, 300)):  # consecutive chunks
            rec.log_series(t[lo:hi], {k: v[lo:hi] for k, v in series.items()}, units={"/energy/kinetic": "J"})
        rec.log_cycles(cycles_n, cycles)
        rec.log_openings(open_t, open_pos, open_pairs)
        rec.log_field("coordination", field, (0.0, 0.1, 0.0, 0.15))
        rec.log_text("load finished", level="WARN")
        rec.set_property("final_settlement", 1.25e-4)
        rec.set_property("fit.B", [0.1, 0.2])
        recording_id = rec.recording_id
        if not footer:
            rec.close(footer=False)
    return dict(
        verts=verts, nverts=nverts, frames_t=frames_t, pos=pos, ang=ang, value=value, count=count,
        sleeper_y=sleeper_y, contacts=contacts, pairs=pairs, t=t, series=series, cycles_n=cycles_n, cycles=cycles,
        open_t=open_t, open_pos=open_pos, open_pairs=open_pairs, field=field, recording_id=recording_id,
    )


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    return path, write_run(path)


# ------------------------------------------------------------------------------------- contract


CONTRACT_TIME = [
    "/sleeper/settlement", "/sleeper/force", "/sleeper/acceleration",
    "/contacts/count", "/contacts/permanent", "/contacts/openings", "/contacts/pairs",
]
CONTRACT_CYCLE = ["/cycles/settlement", "/cycles/permanent_contacts", "/cycles/peak_acceleration"]


def test_every_contract_entity_on_its_timeline(written):
    path, _ = written
    run = load_run(path)
    entities = run.entities()
    for p in CONTRACT_TIME + ["/world/sleeper", "/grains/pose"]:
        assert p in entities, p
        assert "time" in run.timelines(p), p
        assert "cycle" not in run.timelines(p), p
    for p in CONTRACT_CYCLE:
        assert run.timelines(p) == ["cycle"], p
    for p in ("/world/walls", "/grains/shape", "/scene", "/run/status"):
        assert run.timelines(p) == [], p
    # the drawn layers are not in the file by default (record.drawn = false)
    for p in ("/world/grains", "/world/contacts", "/world/openings"):
        assert p not in entities, p


def test_units_written_next_to_scalars(written):
    path, _ = written
    run = load_run(path)
    for p, (unit, description) in ENTITY_DOCS.items():
        if p in run.entities():
            assert run.unit(p) == unit, p
            assert run.description(p) == description
    assert run.unit("/sleeper/settlement") == "m"
    assert run.unit("/sleeper/force") == "N"
    assert run.unit("/sleeper/acceleration") == "m/s2"
    assert run.unit("/cycles/peak_acceleration") == "g"
    assert run.unit("/energy/kinetic") == "J"


def test_scalars_exact_and_times_to_the_nanosecond(written):
    path, w = written
    run = load_run(path)
    for p, values in w["series"].items():
        t, v = run.series(p)
        assert v.dtype == np.float64 and t.dtype == np.float64
        assert len(t) == len(w["t"]) == len(v)
        np.testing.assert_array_equal(v, values)  # exact float64
        assert np.max(np.abs(t - w["t"])) <= 0.5e-9 + 1e-15
    t, h = run.settlement
    np.testing.assert_array_equal(h, w["series"]["/sleeper/settlement"])
    assert t[0] < 0  # before the load: negative times on the same timeline
    for p, values in w["cycles"].items():
        n, v = run.cycle_series(p)
        np.testing.assert_array_equal(n, w["cycles_n"])
        np.testing.assert_array_equal(v, values)


def test_series_chunks_out_of_order_come_back_sorted(tmp_path):
    path = tmp_path / "chunks.rrd"
    t = np.arange(1000) * 1e-3
    v = np.sin(t * 7.0)
    with Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
        for lo in (500, 0, 800, 200):  # chunks arriving out of order
            hi = {500: 800, 0: 200, 800: 1000, 200: 500}[lo]
            rec.log_series(t[lo:hi], {"sleeper/settlement": v[lo:hi]})
    tr, vr = load_run(path).series("/sleeper/settlement")
    assert np.all(np.diff(tr) > 0)
    np.testing.assert_array_equal(vr, v)


def test_poses_exact_and_outlines_rebuilt(written):
    path, w = written
    run = load_run(path)
    t, pos, ang = run.grain_frames()
    np.testing.assert_array_equal(pos, w["pos"])
    np.testing.assert_array_equal(ang, w["ang"])
    assert np.max(np.abs(t - w["frames_t"])) <= 0.5e-9
    verts, nverts = run.grain_shapes()
    np.testing.assert_array_equal(nverts, w["nverts"])
    for i, k in enumerate(nverts):
        np.testing.assert_array_equal(verts[i, :k], w["verts"][i, :k])
    for f in range(len(t)):
        outlines = run.grain_outlines(f)
        assert len(outlines) == N_GRAINS
        expected = grain_outlines_world(w["verts"], w["nverts"], w["pos"][f], w["ang"][f])
        for i, k in enumerate(w["nverts"]):
            np.testing.assert_array_equal(outlines[i], expected[i, :k])
            # independent check of the convention: pos + R(angle) @ v
            c, s = np.cos(w["ang"][f, i]), np.sin(w["ang"][f, i])
            rot = np.array([[c, -s], [s, c]])
            np.testing.assert_allclose(outlines[i], w["pos"][f, i] + w["verts"][i, :k] @ rot.T, rtol=0, atol=1e-15)


def test_drawn_outlines_match_exact_ones_to_float32(written):
    path, w = written
    run = load_run(path)
    t, frames = run.drawn_grain_outlines()
    assert len(frames) == len(w["frames_t"])
    for f, strips in enumerate(frames):
        exact = run.grain_outlines(f)
        assert len(strips) == N_GRAINS
        for s, e in zip(strips, exact):
            assert len(s) == len(e) + 1  # closed strip
            np.testing.assert_allclose(s[:-1], e, atol=1e-7)
            np.testing.assert_array_equal(s[0], s[-1])


def test_per_grain_values_sleeper_and_contacts(written):
    path, w = written
    run = load_run(path)
    _, value = run.grain_values()
    np.testing.assert_array_equal(value, w["value"])
    _, count = run.grain_contact_counts()
    np.testing.assert_array_equal(count, w["count"])
    ts, y = run.sleeper_frames()
    np.testing.assert_array_equal(y, w["sleeper_y"])
    assert len(ts) == len(w["frames_t"])
    tc, pairs = run.contact_pairs()
    assert len(pairs) == len(w["pairs"])
    for p, q in zip(pairs, w["pairs"]):
        np.testing.assert_array_equal(p, q)
    tc, segments = run.contact_frames()
    assert [len(s) for s in segments] == [len(c) for c in w["contacts"]]
    for s, c in zip(segments, w["contacts"]):
        np.testing.assert_array_equal(s, c)  # from the exact poses
    geo = run.geometry()
    assert geo == {"container_width": 0.1, "container_height": 0.15, "sleeper_width": 0.05, "sleeper_height": 0.01}


def test_openings_grouped_by_time_with_pairs(written):
    path, w = written
    run = load_run(path)
    t, pos, pairs = run.openings()
    order = np.argsort(w["open_t"], kind="stable")
    np.testing.assert_allclose(t, w["open_t"][order], atol=1e-9)
    np.testing.assert_array_equal(pos, w["open_pos"][order])  # float64 exact
    np.testing.assert_array_equal(pairs, w["open_pairs"][order])
    assert pairs.dtype == np.int64


def test_properties_scene_and_status(written):
    path, w = written
    run = load_run(path)
    assert run.application_id == "tigrain"
    assert run.recording_id == w["recording_id"]
    assert run.scene == SCENE
    assert isinstance(run.scene["seed"], int) and isinstance(run.scene["load.frequency"], float)
    assert run.scene["contact.friction"] is True
    assert run.scene["grains.single"] == [0.5]  # a one-element list stays a list
    assert run.scene_toml == SCENE_TOML
    assert run.schema_version == tigrain.SCHEMA_VERSION
    assert run.tigrain_version == tigrain.__version__
    assert run.properties["recording.name"] == "synthetic"
    assert run.properties["final_settlement"] == 1.25e-4
    assert run.summary == {"final_settlement": 1.25e-4, "fit.B": [0.1, 0.2]}
    assert run.static("/scene")["grains.count"] == N_GRAINS
    assert run.stop_reason == "completed" and run.ok is True
    assert run.static("/run/status") == {
        "reason": "completed", "ok": True,
        "TextDocument:text": run.static("/run/status")["TextDocument:text"],
        "TextDocument:media_type": "text/markdown",
    }
    assert not run.truncated


def test_fields_and_log(written):
    path, w = written
    run = load_run(path)
    fields = run.fields()
    assert set(fields) == {"coordination"}
    np.testing.assert_array_equal(fields["coordination"].values, w["field"])
    np.testing.assert_array_equal(fields["coordination"].extent, [0.0, 0.1, 0.0, 0.15])
    log = run.log()
    assert [e.text for e in log] == ["deposition started", "load finished"]
    assert log[0].t == pytest.approx(-0.02)
    assert log[1].level == "WARN" and log[1].t == pytest.approx(w["t"].max(), abs=1e-9)


def test_missing_entity_names_path_and_alternatives(written):
    path, _ = written
    run = load_run(path)
    with pytest.raises(KeyError, match="/sleeper/nothing.*available.*/sleeper/settlement"):
        run.series("/sleeper/nothing")
    with pytest.raises(KeyError, match="cycle_series"):
        run.series("/cycles/settlement")


def test_blueprint_stored_in_file_and_rbl(written, tmp_path):
    import rerun as rr

    path, _ = written
    reader = rr.chunk.RrdReader(path)
    assert [b.application_id for b in reader.blueprints()] == ["tigrain"]
    rbl = save_blueprint(tmp_path / "bp.rbl")
    assert rr.chunk.RrdReader(rbl).blueprints()
    assert make_blueprint() is not None
    script = Path(__file__).resolve().parents[1] / "assets" / "make_blueprint.py"
    out = tmp_path / "script.rbl"
    subprocess.run([sys.executable, str(script), "-o", str(out)], check=True, capture_output=True)
    assert out.stat().st_size > 0


def test_rrd_verify_passes(written):
    path, _ = written
    result = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_load_runs_table(tmp_path, written):
    path, _ = written
    folder = tmp_path / "runs"
    folder.mkdir()
    write_run(folder / "b.rrd", n_frames=2, seed=1)
    with Recorder(folder / "a.rrd", scene={"name": "other", "load.frequency": 10.0}, scene_toml="", version="0",
                  schema_version=tigrain.SCHEMA_VERSION):
        pass
    table = load_runs(folder)
    assert isinstance(table, pa.Table)
    assert table.num_rows == 2
    assert table.column("path").to_pylist() == [str(folder / "a.rrd"), str(folder / "b.rrd")]
    assert table.column("stop_reason").to_pylist() == ["completed", "completed"]
    assert table.column("load.frequency").to_pylist() == [10.0, 30.0]
    assert table.column("seed").to_pylist() == [None, 7]
    assert table.column("final_settlement").to_pylist() == [None, 1.25e-4]
    assert table.column("ok").to_pylist() == [True, True]
    assert load_runs([path]).num_rows == 1


# ------------------------------------------------------------------------------- failure modes


def test_context_manager_records_the_error(tmp_path):
    path = tmp_path / "err.rrd"
    with pytest.raises(ValueError, match="boom"):
        with Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
            rec.log_series([0.0, 0.1], {"/sleeper/settlement": [0.0, 1.0]})
            raise ValueError("boom")
    run = load_run(path)
    assert run.stop_reason == "error: ValueError: boom"
    assert run.ok is False
    np.testing.assert_array_equal(run.settlement[1], [0.0, 1.0])


def test_close_is_idempotent_and_final(tmp_path):
    path = tmp_path / "c.rrd"
    rec = Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION)
    rec.close("stopped early: test", ok=False)
    rec.close("completed", ok=True)
    assert rec.closed
    with pytest.raises(RecordingError, match="closed"):
        rec.log_series([0.0], {"/x": [1.0]})
    assert load_run(path).stop_reason == "stopped early: test"


def test_stop_signal_reason_via_context_manager(tmp_path):
    path = tmp_path / "s.rrd"
    with pytest.raises(StopSignal):
        with Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION):
            raise StopSignal(signal.SIGTERM)
    assert load_run(path).stop_reason == "terminated by SIGTERM"


@pytest.mark.parametrize(
    "make_path, message",
    [
        (lambda d: d / "missing" / "run.rrd", "does not exist"),
        (lambda d: d, "is a directory"),
        (lambda d: d / "folder.rrd", "is a directory"),
        (lambda d: d / "run.txt", ".rrd"),
        (lambda d: d / "afile" / "run.rrd", "not a folder"),
    ],
)
def test_unwritable_path_raises_before_anything(tmp_path, make_path, message):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.rrd").mkdir()
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(RecordingError, match=message):
        Recorder(make_path(tmp_path), scene={"a": 1}, scene_toml="", version="0", schema_version=1)
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores folder permissions")
def test_read_only_folder_raises(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(RecordingError, match="cannot write"):
            check_output_path(folder / "run.rrd")
    finally:
        folder.chmod(0o700)


def test_bad_scene_value_raises_and_leaves_no_file(tmp_path):
    path = tmp_path / "bad.rrd"
    with pytest.raises(RecordingError, match="'grains.shape'"):
        Recorder(path, scene={"grains.shape": object()}, scene_toml="", version="0", schema_version=1)
    assert not path.exists()


def test_unknown_schema_version_refused(tmp_path):
    path = tmp_path / "future.rrd"
    with Recorder(path, scene={"a": 1}, scene_toml="", version="9.9", schema_version=999):
        pass
    with pytest.raises(RecordingReadError) as info:
        load_run(path)
    message = str(info.value)
    assert str(path) in message and "999" in message and "supported: 1" in message


def test_not_a_recording_refused(tmp_path):
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording\n")
    with pytest.raises(RecordingReadError, match="not a Rerun recording"):
        load_run(text)
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "absent.rrd")

    other = bare_recording(tmp_path / "other.rrd", application_id="someone_else", recording_id="x")
    with pytest.raises(RecordingReadError, match="someone_else"):
        load_run(other)


def test_truncated_tail_is_read_up_to_last_complete_message(written, tmp_path):
    path, w = written
    data = path.read_bytes()
    part = tmp_path / "footer_cut.rrd"
    part.write_bytes(data[:-7])  # inside the footer: every data message is complete
    run = load_run(part)
    assert run.stop_reason == "completed"
    np.testing.assert_array_equal(run.settlement[1], w["series"]["/sleeper/settlement"])
    for cut in (len(data) * 3 // 4, len(data) // 2 + 5):
        part = tmp_path / f"cut{cut}.rrd"
        part.write_bytes(data[:cut])  # inside a message
        run = load_run(part)
        assert run.truncated
        assert run.scene == SCENE
        assert "/grains/shape" in run.entities()


def test_auto_flush_writes_without_explicit_flush(tmp_path):
    path = tmp_path / "auto.rrd"
    rec = Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=1, flush_interval_s=0.05)
    size0 = path.stat().st_size
    rec.log_series(np.arange(2000) * 1e-3, {"/sleeper/settlement": np.arange(2000.0)})
    time.sleep(0.1)
    rec.log_series(np.array([3.0]), {"/sleeper/settlement": np.array([1.0])})  # past the interval: flushes
    assert path.stat().st_size > size0 + 8000
    rec.close()


def test_install_stop_handlers_restores(tmp_path):
    rec = Recorder(tmp_path / "h.rrd", scene={"a": 1}, scene_toml="", version="0", schema_version=1)
    before = signal.getsignal(signal.SIGTERM)
    restore = install_stop_handlers(rec)
    assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    restore()
    assert signal.getsignal(signal.SIGTERM) == before
    rec.close()


# ---------------------------------------------------------------------------- child processes

CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from tigrain.io.recorder import Recorder
    from tigrain.io.stop import install_stop_handlers
    rec = Recorder(sys.argv[1], scene={"name": "child", "load.frequency": 30.0}, scene_toml="x = 1",
                   version="0", schema_version=1, flush_interval_s=0.05)
    install_stop_handlers(rec)
    with rec:
        k = 0
        while True:
            t = k * 0.01 + np.arange(10) * 1e-3
            rec.log_series(t, {"/sleeper/settlement": t * 2.0})
            rec.flush()
            print(k, flush=True)
            k += 1
            time.sleep(0.02)
    """
)


def run_child_until(path: Path, sig: int, flushes: int = 4) -> tuple[int, int]:
    """Start the logging child, wait for ``flushes`` flushed chunks, send ``sig``; return (last chunk, rc)."""
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last = -1
    try:
        deadline = time.monotonic() + 30
        while last < flushes - 1:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError(f"child ended early: {proc.stderr.read()}")
            last = int(line)
            assert time.monotonic() < deadline
        proc.send_signal(sig)
        rc = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return last, rc


def test_exit_without_close_is_recorded(tmp_path):
    path = tmp_path / "unclosed.rrd"
    code = (
        "import sys; from tigrain.io.recorder import Recorder\n"
        "rec = Recorder(sys.argv[1], scene={'a': 1}, scene_toml='', version='0', schema_version=1)\n"
        "rec.log_series([0.0, 1.0], {'/sleeper/settlement': [0.0, 2.0]})\n"
        "sys.exit(3)\n"
    )
    assert subprocess.run([sys.executable, "-c", code, str(path)], timeout=60).returncode == 3
    run = load_run(path)
    assert run.stop_reason == "process exited without closing the recording"
    assert run.ok is False
    assert run.settlement[1].tolist() == [0.0, 2.0]


def test_sigkill_leaves_file_readable_up_to_last_flush(tmp_path):
    path = tmp_path / "killed.rrd"
    last, rc = run_child_until(path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    run = load_run(path)
    assert run.stop_reason is None and run.ok is False
    assert run.scene["name"] == "child"
    t, h = run.settlement
    assert len(t) >= 10 * (last + 1)  # everything up to the last flush the child reported
    np.testing.assert_allclose(h, 2.0 * t, rtol=0, atol=2e-9)  # the child logged h = 2 t
    assert np.all(np.diff(t) > 0)


def test_sigint_closes_with_interrupted(tmp_path):
    path = tmp_path / "interrupted.rrd"
    last, _ = run_child_until(path, signal.SIGINT)
    run = load_run(path)
    assert run.stop_reason == "interrupted (KeyboardInterrupt)"
    assert run.ok is False
    assert len(run.settlement[0]) >= 10 * (last + 1)
    assert not run.truncated


def test_sigterm_closes_with_terminated(tmp_path):
    path = tmp_path / "terminated.rrd"
    last, rc = run_child_until(path, signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM
    run = load_run(path)
    assert run.stop_reason == "terminated by SIGTERM"
    assert len(run.settlement[0]) >= 10 * (last + 1)


# ----------------------------------------------------------------------------------- viewers


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_viewer_warns_and_file_is_written(tmp_path):
    path = tmp_path / "v.rrd"
    start = time.monotonic()
    with pytest.warns(RuntimeWarning, match="no viewer listens"):
        rec = Recorder(path, scene={"a": 1}, scene_toml="", version="0", schema_version=1,
                       connect=f"rerun+http://127.0.0.1:{free_port()}/proxy")
    rec.log_series([0.0], {"/sleeper/settlement": [1.0]})
    rec.close()
    assert time.monotonic() - start < 3.0
    assert load_run(path).settlement[1].tolist() == [1.0]


def test_bad_viewer_url_raises(tmp_path):
    with pytest.raises(RecordingError, match="not a Rerun gRPC URL"):
        Recorder(tmp_path / "u.rrd", scene={"a": 1}, scene_toml="", version="0", schema_version=1, connect="localhost:9876")
    with pytest.raises(RecordingError, match="not both"):
        Recorder(tmp_path / "u.rrd", scene={"a": 1}, scene_toml="", version="0", schema_version=1,
                 spawn=True, connect="rerun+http://127.0.0.1:9876/proxy")


def test_spawn_without_display_warns(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.warns(RuntimeWarning, match="no display"):
        rec = Recorder(tmp_path / "sp.rrd", scene={"a": 1}, scene_toml="", version="0", schema_version=1, spawn=True)
    rec.close()
    assert load_run(tmp_path / "sp.rrd").ok


def test_connect_streams_to_a_running_server(tmp_path):
    port = free_port()
    received = tmp_path / "received.rrd"
    from apps.view import rerun_command
    from test_determinism import _equal

    server = subprocess.Popen(
        rerun_command() + ["--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", str(received)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 15
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "rerun server did not start"
                time.sleep(0.1)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            rec = Recorder(tmp_path / "local.rrd", scene={"name": "live"}, scene_toml="", version="0",
                           schema_version=1, connect=f"rerun+http://127.0.0.1:{port}/proxy")
        rec.log_series(np.arange(5) * 0.1, {"/sleeper/settlement": np.arange(5.0)})
        square = np.array([[[-1, -1], [1, -1], [1, 1], [-1, 1]]], dtype=float) * 1e-3
        rec.log_geometry_static(square, np.array([4]), 0.01, 0.01)
        rec.log_frame(0.1, np.array([[2e-3, 1e-3]]), np.zeros(1), sleeper_y=5e-3,
                      contact_pairs=np.array([[0, 1]]))
        rec.close()
        deadline = time.monotonic() + 10
        while True:  # the server writes what it received
            try:
                run = load_run(received)
                if "/sleeper/settlement" in run.entities() and run.stop_reason == "completed":
                    break
            except (RecordingReadError, FileNotFoundError, OSError):
                pass
            assert time.monotonic() < deadline, "the viewer stream did not arrive"
            time.sleep(0.2)
        assert run.recording_id == load_run(tmp_path / "local.rrd").recording_id
        np.testing.assert_array_equal(run.settlement[1], np.arange(5.0))
        # the live viewer gets the drawn layers, the file (record.drawn false) does not
        assert "/world/grains" in run.entities() and "/world/grains" not in load_run(tmp_path / "local.rrd").entities()
        assert _equal(run.grain_frames(), load_run(tmp_path / "local.rrd").grain_frames())
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_geometry_reads_the_walls_of_schema_1(tmp_path, monkeypatch):
    """Schema 1 named the walls' sizes after the scene keys (``container_width``); schema 2
    calls them ``width`` and ``height`` (the viewer's merged schema refused the first)."""
    path = tmp_path / "run.rrd"
    write_run(path)
    run = load_run(path)
    assert run.geometry()["container_width"] == 0.1
    old = {"container_width": 0.2, "container_height": 0.3}
    original = run._static_values
    monkeypatch.setattr(run, "_static_values", lambda p, **kw: old if p == "/world/walls"
                        else original(p, **kw))
    assert run.geometry()["container_width"] == 0.2 and run.geometry()["container_height"] == 0.3


def test_expected_bytes_is_the_main_jobs_measured_budget():
    """The estimate a sweep prints before it starts (tigrain.io.size) gives the main job the
    167 MB docs/recording.md measured while it ran, and scales with frames, grains, openings
    and the drawn layers."""
    import dataclasses

    from tigrain.io.size import expected_bytes
    from tigrain.scene import load_scene

    main = load_scene(Path(__file__).resolve().parent.parent / "assets/scenes/partial.toml")
    assert main.load.cycles == 1000 and 165e6 < expected_bytes(main) < 170e6
    setup = expected_bytes(main, 0)  # the set-up's frames and the once-a-run entities
    assert 0 < setup < 2e6
    assert abs(100 * (expected_bytes(main, 10) - setup) - (expected_bytes(main) - setup)) < 100
    record = main.record
    fewer = dataclasses.replace(main, record=dataclasses.replace(record, frames_per_cycle=2))
    quiet = dataclasses.replace(main, record=dataclasses.replace(record, openings=False))
    drawn = dataclasses.replace(main, record=dataclasses.replace(record, drawn=True))
    assert expected_bytes(fewer) < 0.65 * expected_bytes(main)  # the frames: half the file
    assert 0.65 * expected_bytes(main) < expected_bytes(quiet) < 0.8 * expected_bytes(main)
    assert 2 * expected_bytes(main) < expected_bytes(drawn) < 2.3 * expected_bytes(main)


def test_a_completed_recording_is_compacted_with_every_value_kept(tmp_path):
    """The rewrite at a completed run's end (tigrain.io.rrd.RrdFile.add_footer) merges the
    many small chunks of the flushes into fewer, and every entity reads back the same."""
    import warnings

    import rerun as rr
    from test_determinism import _equal

    def chunks(path):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = rr.chunk.RrdReader(path)
            return sum(1 for store in reader.recordings() for _ in reader.stream(store=store))

    plain, compact = tmp_path / "plain.rrd", tmp_path / "compact.rrd"
    write_run(plain, n_frames=40, footer=False)
    write_run(compact, n_frames=40)
    assert chunks(compact) < chunks(plain)  # (the bytes it saves: docs/recording.md)
    assert compact.read_bytes()[-16:].find(b"RRF2FOOT") >= 0  # and it has the footer
    a, b = load_run(plain), load_run(compact)
    assert a.entities() == b.entities()
    for entity in a.entities():
        for timeline in a.timelines(entity) or [None]:
            if timeline == "time" and entity.startswith(("/sleeper", "/contacts/count",
                                                         "/contacts/permanent", "/energy")):
                assert _equal(a.series(entity), b.series(entity)), entity
    assert _equal(a.grain_frames(), b.grain_frames())
    assert _equal(a.openings(), b.openings())
    assert _equal(a.cycle_series("/cycles/settlement"), b.cycle_series("/cycles/settlement"))
    assert _equal(a.drawn_grain_outlines(), b.drawn_grain_outlines())
    assert _equal(a.contact_frames(), b.contact_frames())
    assert a.summary == b.summary and a.scene_toml == b.scene_toml


def test_drawn_layers_are_made_from_the_exact_data(tmp_path):
    """Without ``record.drawn`` the file keeps the exact data only and reads back the same as
    one with the drawn layers; ``write_drawn`` makes those layers afterwards from the exact
    data, every drawn value as the recorder drew it live, bit for bit."""
    from apps.view import write_drawn
    from benchmarks.drawn_layers import differences, drawn_components
    from test_determinism import _equal

    lean, full, drawn = tmp_path / "lean.rrd", tmp_path / "full.rrd", tmp_path / "lean.drawn.rrd"
    write_run(lean, n_frames=12)
    write_run(full, n_frames=12, drawn=True)
    a, b = load_run(lean), load_run(full)
    assert set(b.entities()) - set(a.entities()) == {"/world/grains", "/world/contacts", "/world/openings"}
    for name in ("grain_frames", "grain_values", "grain_contact_counts", "sleeper_frames",
                 "contact_pairs", "contact_frames", "openings", "drawn_grain_outlines"):
        assert _equal(getattr(a, name)(), getattr(b, name)()), name
    assert lean.stat().st_size < full.stat().st_size

    write_drawn(lean, drawn, progress=False)
    assert {entity for entity, _ in drawn_components(drawn)} == {
        "/world/grains", "/world/contacts", "/world/sleeper", "/world/openings"}
    assert differences(drawn, full) == []
    # the viewer merges the two files: one recording
    import rerun as rr
    assert rr.chunk.RrdReader(drawn).recordings()[0].recording_id == a.recording_id
