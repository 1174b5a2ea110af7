"""``tigrain view``: argument errors, the no-display path, and the commands it would run."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

import tigrain
from analysis.io import load_run
from apps import cli, view
from tigrain.io.recorder import Recorder


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("view") / "run.rrd"
    with Recorder(path, scene={"name": "v"}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
        rec.log_series([0.0, 0.1], {"/sleeper/settlement": [0.0, 1e-5]})
    return path


@pytest.fixture
def no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_missing_file_is_a_user_error(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path / "absent.rrd")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_folder_and_wrong_suffix_are_user_errors(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path)]) == 2
    assert "folder" in capsys.readouterr().err
    other = tmp_path / "notes.txt"
    other.write_text("x")
    assert cli.main(["view", str(other)]) == 2
    assert "not a Rerun file" in capsys.readouterr().err


def test_bad_port_is_a_user_error(recording, capsys):
    assert cli.main(["view", str(recording), "--web", "--web-port", "70000"]) == 2
    assert "not a valid port" in capsys.readouterr().err


def test_no_display_says_what_to_do(recording, no_display, capsys, monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("no viewer may be started without a display")

    monkeypatch.setattr(subprocess, "call", refuse)
    monkeypatch.setattr(subprocess, "Popen", refuse)
    assert cli.main(["view", str(recording)]) == 1
    err = capsys.readouterr().err
    assert "no display" in err
    assert f"rerun {recording.name}" in err
    assert "tigrain render" in err
    assert "--web" in err


def test_has_display_reads_the_environment(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    assert view.has_display({"DISPLAY": ":0"})
    assert view.has_display({"WAYLAND_DISPLAY": "wayland-0"})
    assert not view.has_display({})


def test_with_display_runs_the_wheel_viewer(recording, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("DISPLAY", ":99")
    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert cli.main(["view", str(recording)]) == 0
    assert calls == [view.rerun_command() + [str(recording)]]
    assert Path(calls[0][0]).exists()


@pytest.fixture(scope="module")
def with_frames(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of three frames of two grains, without its drawn layers."""
    import numpy as np

    path = tmp_path_factory.mktemp("view") / "frames.rrd"
    square = np.array([[[-1, -1], [1, -1], [1, 1], [-1, 1]]] * 2, dtype=float) * 1e-3
    with Recorder(path, scene={"name": "v"}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
        rec.log_geometry_static(square, np.array([4, 4]), 0.01, 0.01)
        for k in range(3):
            rec.log_frame(k * 0.01, np.array([[2e-3, 1e-3], [4e-3, 1e-3 + k * 1e-4]]), np.zeros(2),
                          sleeper_y=5e-3, contact_pairs=np.array([[0, 1], [0, 2]]))
    return path


def test_a_recording_without_drawn_layers_is_drawn_first(with_frames, monkeypatch, capsys):
    """The viewer gets the recording and its drawn layers (same recording id, merged by the
    viewer); the drawn file lives as long as the viewer, ``--drawn-to`` keeps it."""
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("DISPLAY", ":99")
    seen = []

    def call(cmd):
        drawn = Path(cmd[-1])
        seen.append((cmd, drawn.is_file() and drawn.stat().st_size > 0))
        return 0

    monkeypatch.setattr(subprocess, "call", call)
    assert cli.main(["view", str(with_frames)]) == 0
    (cmd, existed), = seen
    assert cmd[:-1] == view.rerun_command() + [str(with_frames)] and cmd[-1].endswith("frames.drawn.rrd")
    assert existed and not Path(cmd[-1]).exists()
    kept = with_frames.with_name("kept.drawn.rrd")
    assert cli.main(["view", str(with_frames), "--drawn-to", str(with_frames.with_name("kept.rrd"))]) == 2
    assert cli.main(["view", str(with_frames), "--drawn-to", str(kept)]) == 0
    assert f"rerun {with_frames} {kept}" in capsys.readouterr().err
    from analysis.io import recordings_in
    assert recordings_in(with_frames.parent) == [with_frames]  # a folder's runs leave it out
    import rerun as rr
    store = rr.chunk.RrdReader(kept).recordings()[0]
    assert store.recording_id == load_run(with_frames).recording_id
    assert {c.entity_path for c in rr.chunk.RrdReader(kept).stream(store=store)} == {
        "/__properties", "/world/grains", "/world/sleeper", "/world/contacts"}
    assert cli.main(["view", str(with_frames), "--drawn-to", str(with_frames)]) == 2


def test_several_recordings_open_together_each_drawn(with_frames, recording, tmp_path, monkeypatch):
    """Recordings open together (one viewer, one blueprint), each one without its drawn
    layers drawn first; a blueprint and another application's recording are passed as they are."""
    import rerun as rr

    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("DISPLAY", ":99")
    other = tmp_path / "other.rrd"
    rr.RecordingStream("someone_else").save(str(other))
    blueprint = Path(__file__).resolve().parents[1] / "assets" / "blueprint.rbl"
    seen = []
    monkeypatch.setattr(subprocess, "call", lambda cmd: seen.append(cmd) or 0)
    items = [blueprint, with_frames, recording, other, with_frames]
    assert cli.main(["view", *map(str, items)]) == 0
    (cmd,) = seen
    given, drawn = cmd[len(view.rerun_command()):][:5], cmd[len(view.rerun_command()) + 5:]
    assert given == [str(p) for p in items]
    assert [Path(d).name for d in drawn] == ["0-frames.drawn.rrd", "1-frames.drawn.rrd"]
    assert cli.main(["view", str(with_frames), str(recording), "--drawn-to", str(tmp_path / "x.drawn.rrd")]) == 2


def test_web_url_is_loopback():
    url = view.web_url(9090, 9876)
    assert url.startswith("http://127.0.0.1:9090/?url=")
    assert "127.0.0.1%3A9876%2Fproxy" in url


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_serves_on_loopback(recording, tmp_path):
    web, grpc = free_port(), free_port()
    log = tmp_path / "view.log"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "apps.cli", "view", str(recording), "--web", "--web-port", str(web), "--grpc-port", str(grpc)],
        stdout=subprocess.DEVNULL, stderr=open(log, "w"), env=env, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 20
        status = None
        while status is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=1) as response:
                    status = response.status
            except OSError:
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "web viewer did not come up"
                time.sleep(0.2)
        assert status == 200
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=15)
        err = log.read_text()
        assert f"http://127.0.0.1:{web}/?url=" in err
        # the server went away with the command
        with pytest.raises(OSError):
            urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=1)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


VULKAN_ICDS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")


def _software_vulkan() -> bool:
    return any(Path(d).is_dir() and any(Path(d).glob("lvp_icd*.json")) for d in VULKAN_ICDS)


def test_a_real_viewer_opens_the_recording_and_draws_the_layer(tmp_path, tmp_path_factory):
    """The wheel's native viewer under a virtual X display (Xvfb) with Mesa's software
    Vulkan (lavapipe) opens a real run's recording and takes a screenshot of it: the stored
    layout with the layer drawn (the grains' colours in the layer view), not an empty
    window, and no data source that failed to load. The screenshot is kept as the test's
    artefact (``test-artefacts/viewer.png``)."""
    import shutil

    import imageio.v3 as iio
    import numpy as np

    import recordings

    missing = [name for name, ok in (("xvfb-run (Debian's xvfb)", shutil.which("xvfb-run")),
                                     ("Mesa's software Vulkan (mesa-vulkan-drivers)",
                                      _software_vulkan())) if not ok]
    if missing:
        pytest.skip("no " + " and no ".join(missing) + ": the viewer cannot draw here "
                    "(apt-get install xvfb mesa-vulkan-drivers)")
    rrd = recordings.recording(tmp_path_factory, *recordings.SHORT)
    drawn = view.write_drawn(rrd, tmp_path / "run.drawn.rrd", progress=False)  # as `tigrain view` does
    shot = tmp_path / "viewer.png"
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1400x1000x24", *view.rerun_command(), str(rrd), str(drawn),
           "--window-size", "1280x900", "--screenshot-to", str(shot)]
    env = dict(os.environ, XDG_RUNTIME_DIR=str(tmp_path))
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    log = done.stdout + done.stderr
    assert done.returncode == 0 and shot.is_file(), log[-3000:]
    assert "Data source failed" not in log, log[-3000:]
    artefacts = Path(__file__).resolve().parents[1] / "test-artefacts"
    artefacts.mkdir(exist_ok=True)
    shutil.copyfile(shot, artefacts / "viewer.png")
    image = iio.imread(shot)[..., :3].astype(int)
    h, w = image.shape[:2]
    layer = image[int(0.04 * h):int(0.57 * h), int(0.16 * w):int(0.52 * w)]  # the layer view
    saturation = layer.max(axis=-1) - layer.min(axis=-1)
    assert np.count_nonzero(saturation > 60) > 2000, "the layer view is blank"
