"""``tigrain render``: PNG frames and an .mp4 drawn off-screen from a synthetic recording."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tigrain
from apps import cli
from apps.render import frame_indices, frame_title, load_frequency
from tigrain.io.recorder import Recorder

N_GRAINS = 20
N_FRAMES = 8


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small run: hexagons in a box, a sleeper, settlement, per-grain values and counts."""
    path = tmp_path_factory.mktemp("render") / "run.rrd"
    rng = np.random.default_rng(3)
    a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    verts = np.repeat((0.005 * np.stack([np.cos(a), np.sin(a)], axis=1))[None], N_GRAINS, axis=0)
    nverts = np.full(N_GRAINS, 6)
    base = np.stack([0.006 + 0.011 * (np.arange(N_GRAINS) % 5), 0.006 + 0.01 * (np.arange(N_GRAINS) // 5)], axis=1)
    scene = {"name": "render-test", "load.frequency": 30.0, "grains.count": N_GRAINS}
    with Recorder(path, scene=scene, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
        rec.log_geometry_static(verts, nverts, 0.06, 0.05, sleeper_width=0.03, sleeper_height=0.006)
        t_frames = np.linspace(-0.01, 0.06, N_FRAMES)
        for k, t in enumerate(t_frames):
            rec.log_frame(
                t, base + 1e-4 * rng.standard_normal((N_GRAINS, 2)), rng.uniform(0, 1, N_GRAINS),
                sleeper_y=0.045 - 1e-5 * k, grain_value=rng.uniform(0, 1e-4, N_GRAINS),
                contact_pairs=np.stack([np.arange(N_GRAINS - 1), np.arange(1, N_GRAINS)], axis=1),
            )
        t = np.linspace(-0.01, 0.06, 200)
        rec.log_series(t, {"/sleeper/settlement": np.maximum(t, 0) * 1e-3})
    return path


@pytest.fixture(autouse=True)
def headless(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_pngs_written(recording, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "frames"
    assert cli.main(["render", str(recording), "-o", str(out), "--width", "320", "--max-frames", "3"]) == 0
    files = sorted(out.glob("frame_*.png"))
    assert [f.name for f in files] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    image = iio.imread(files[0])
    assert image.shape[1] == 320 and image.shape[0] % 2 == 0
    assert image[..., :3].std() > 5  # something was drawn


def test_every_and_colour_options(recording, tmp_path):
    out = tmp_path / "every"
    assert cli.main(["render", str(recording), "-o", str(out), "--width", "200", "--every", "3",
                     "--color", "contacts", "--contacts"]) == 0
    assert len(list(out.glob("*.png"))) == len(range(0, N_FRAMES, 3))
    out = tmp_path / "plain"
    assert cli.main(["render", str(recording), "-o", str(out), "--width", "200", "--max-frames", "1", "--color", "none"]) == 0
    assert len(list(out.glob("*.png"))) == 1


def test_mp4_written_and_decodable(recording, tmp_path):
    import imageio.v2 as imageio

    video = tmp_path / "run.mp4"
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    result = subprocess.run(
        [sys.executable, "-m", "apps.cli", "render", str(recording), "-o", str(video), "--width", "322", "--fps", "10"],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "frames" in result.stderr  # plain progress lines when stderr is not a terminal
    assert video.stat().st_size > 0
    reader = imageio.get_reader(str(video), format="FFMPEG")
    try:
        frames = [f for f in reader]
        meta = reader.get_meta_data()
    finally:
        reader.close()
    assert len(frames) == N_FRAMES
    h, w = frames[0].shape[:2]
    assert w == 322 and h % 2 == 0
    assert meta.get("fps") == pytest.approx(10.0)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--every", "0"], "--every"),
        (["--max-frames", "0"], "--max-frames"),
        (["--fps", "0"], "--fps"),
        (["--width", "10"], "--width"),
    ],
)
def test_bad_options_are_user_errors(recording, tmp_path, capsys, extra, message):
    assert cli.main(["render", str(recording), "-o", str(tmp_path / "x")] + extra) == 2
    assert message in capsys.readouterr().err


def test_input_errors(tmp_path, recording, capsys):
    assert cli.main(["render", str(tmp_path / "absent.rrd"), "-o", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    junk = tmp_path / "junk.rrd"
    junk.write_text("nope")
    assert cli.main(["render", str(junk), "-o", str(tmp_path / "o")]) == 2
    assert "not a Rerun recording" in capsys.readouterr().err
    assert cli.main(["render", str(recording), "-o", str(tmp_path / "a.gif")]) == 2
    assert "only .mp4" in capsys.readouterr().err
    empty = tmp_path / "empty.rrd"
    with Recorder(empty, scene={"a": 1}, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION):
        pass
    assert cli.main(["render", str(empty), "-o", str(tmp_path / "o")]) == 2
    assert "no grain frames" in capsys.readouterr().err


def test_titles_and_frame_selection():
    assert load_frequency({"load.frequency": 30.0}) == 30.0
    assert load_frequency({}) is None
    assert frame_title("x", -0.01, 30.0, None) == "x   t = -0.0100 s   before loading"
    assert frame_title("", 0.05, 30.0, 1.5e-4) == "t = +0.0500 s   cycle 2   h = 0.150 mm"
    # a frame at the end of the fifth and last cycle is in cycle 5, not 6; t = 0 starts it
    assert "cycle 5" in frame_title("", 5 / 30.0, 30.0, None)
    assert "load starts" in frame_title("", 0.0, 30.0, None)
    np.testing.assert_array_equal(frame_indices(10, 3, None), [0, 3, 6, 9])
    np.testing.assert_array_equal(frame_indices(10, 1, 2), [0, 1])
