"""``tigrain view RUN.rrd [MORE.rrd ...]``: open recordings in the Rerun viewer, together.

The viewer binary ships in the rerun-sdk wheel (what ``python -m rerun`` runs). A native window needs a
display; without one (no DISPLAY / WAYLAND_DISPLAY on Linux) the command says what to do
instead and exits with status 1. ``--web`` serves the recording to a browser through Rerun's
web viewer, bound to 127.0.0.1 only.

A recording keeps the exact data only (schema 3, ``record.drawn = false``): the command then
draws the grains, the contact network, the sleeper and the openings from it first
(:func:`write_drawn`, into a temporary file with the same recording id)
and opens both files, which the viewer shows as one recording. ``--drawn-to FILE`` writes
that file and stops, for ``rerun RUN.rrd FILE`` on another machine.
"""

from __future__ import annotations

import argparse
import os
import signal
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import rerun as rr

from analysis.io import RecordingReadError, Run, load_run
from apps.cli import UserError
from tigrain.io.drawing import Drawing, sleeper_size
from tigrain.io.schema import APPLICATION_ID, DRAWN_SUFFIX, PATH_OPENINGS_DRAWN, TIMELINE_TIME
from tigrain.io.viewer import has_display  # noqa: F401  (tests reach it as view.has_display)

HELP = "open recordings in the Rerun viewer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", nargs="+", help="recording file(s) (.rrd; a blueprint .rbl too), opened together")
    parser.add_argument(
        "--web",
        action="store_true",
        help="serve the recording to a browser on 127.0.0.1 instead of opening a native window",
    )
    parser.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer (default 9090)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="gRPC port the web viewer reads from (default 9876)")
    parser.add_argument("--drawn-to", metavar="FILE",
                        help="write the drawn layers of a recording without them to FILE (.rrd) and stop; "
                             "open both with `rerun RUN.rrd FILE`")


def web_url(web_port: int, grpc_port: int) -> str:
    """Browser URL of the web viewer reading the local gRPC server."""
    grpc = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc, safe='')}"


def no_display_message(path: Path, web_port: int, grpc_port: int) -> str:
    return (
        f"tigrain view: cannot open a viewer window: no display (DISPLAY and WAYLAND_DISPLAY are unset).\n"
        f"Instead:\n"
        f"  * copy '{path}' to a machine with a display and run `tigrain view {path.name}`, or\n"
        f"    `rerun {path.name}` (pip install rerun-sdk==0.41.*) with the drawn layers that\n"
        f"    `tigrain view {path} --drawn-to {path.stem}.drawn.rrd` writes beside it, or\n"
        f"  * draw it off-screen: `tigrain render {path} -o frames/` or `-o {path.stem}.mp4`, or\n"
        f"  * serve it to a browser: `tigrain view {path} --web`, then open the printed URL\n"
        f"    (from another machine: ssh -L {web_port}:127.0.0.1:{web_port} -L {grpc_port}:127.0.0.1:{grpc_port} HOST)."
    )


def rerun_command() -> list[str]:
    """The command that runs the Rerun CLI shipped in the rerun-sdk wheel.

    The binary itself when it can be found (as ``python -m rerun`` would), so that stopping
    the process stops the viewer/server; ``python -m rerun`` otherwise, whose wrapper does not
    pass a termination on to the binary.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return [override]
    try:
        import rerun_cli
    except ImportError:
        return [sys.executable, "-m", "rerun"]
    folder = Path(rerun_cli.__file__).parent
    suffix = ".exe" if sys.platform.startswith("win") else ""
    candidates = [folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun"] if sys.platform == "darwin" else []
    candidates.append(folder / f"rerun{suffix}")
    for candidate in candidates:
        if candidate.exists():
            return [str(candidate)]
    return [sys.executable, "-m", "rerun"]


def _check_port(name: str, port: int) -> None:
    if not 1 <= port <= 65535:
        raise UserError(f"{name} {port} is not a valid port (1-65535)")


def _serve(cmd: list[str]) -> int:
    """Run the web-viewer server in the foreground; stop it on Ctrl-C or SIGTERM."""

    def on_terminate(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, on_terminate) if threading.current_thread() is threading.main_thread() else None
    proc = subprocess.Popen(cmd)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _ns(t: np.ndarray) -> np.ndarray:
    """Integer ns of times the reader gave in seconds (``ns / 1e9``, which rounds back exactly)."""
    return np.rint(np.asarray(t) * 1e9).astype(np.int64)


def _frames(run: Any, t: np.ndarray, pos: np.ndarray, ang: np.ndarray) -> Iterator[
        tuple[int, np.ndarray, np.ndarray, float | None, np.ndarray | None, np.ndarray | None,
              np.ndarray | None]]:
    """Each frame of a recording (its ``grain_frames()``), in time order: (t ns, pos, angle,
    sleeper y, value, pairs, count), the optional parts None where the frame has none."""
    values = run.pose_component("value", np.float64)
    counts = run.pose_component("contact_count", np.int64)
    pairs: dict[float, np.ndarray] = {}  # by time: logged with their frame, at its time
    if run.has_contact_pairs():
        tp, per_frame = run.contact_pairs()
        pairs = dict(zip(tp.tolist(), per_frame))
    sleeper: dict[float, float] = {}
    if run.has_sleeper_frames():
        ts, ys = run.sleeper_frames()
        sleeper = dict(zip(ts.tolist(), ys.tolist()))
    for k, (tk, ns) in enumerate(zip(t.tolist(), _ns(t).tolist())):
        yield ns, pos[k], ang[k], sleeper.get(tk), values[k], pairs.get(tk), counts[k]


def write_drawn(run_path: str | os.PathLike[str], out: str | os.PathLike[str],
                progress: bool = True) -> Path:
    """Write the drawn layers of recording ``run_path`` to ``out`` (a second ``.rrd`` with
    the same application and recording id; open both together: ``rerun RUN.rrd OUT.rrd``).

    The outlines, the contact network, the sleeper's box and the openings' points, each as
    the recorder draws them live (:class:`Drawing`); nothing else. A recording that already
    has them (``record.drawn = true``, or written before schema 3) needs none.
    """
    run = load_run(run_path)
    verts, nverts = run.grain_shapes()
    geometry = run.geometry()
    drawing = Drawing(verts, nverts, sleeper_size(geometry["container_width"], geometry["container_height"],
                                                  geometry.get("sleeper_width"), geometry.get("sleeper_height")))
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=run.recording_id)
    stream = rec.binary_stream()
    start = run.properties.get("recording.start_time")
    if isinstance(start, int):  # the run's, not this stream's own
        rec.send_recording_start_time_nanos(start)
    started = last = time.monotonic()
    t, positions, angles = run.grain_frames()
    for k, (t_ns, pos, ang, y, value, pairs, count) in enumerate(_frames(run, t, positions, angles)):
        rec.set_time(TIMELINE_TIME, duration=np.timedelta64(t_ns, "ns"))
        for path, archetypes in drawing.frame(pos, ang, y, value, pairs, count):
            rec.log(path, *archetypes, strict=True)
        if progress and k % 500 == 499 and time.monotonic() - last > 5.0:
            last = time.monotonic()
            print(f"[draw] frame {k + 1:,}/{len(t):,}, {last - started:.0f} s", file=sys.stderr, flush=True)
    ot, opos, opairs = run.openings()
    if len(ot):
        times, lengths = np.unique(_ns(ot), return_counts=True)
        rec.send_columns(PATH_OPENINGS_DRAWN,
                         indexes=[rr.TimeColumn(TIMELINE_TIME, duration=times.astype("timedelta64[ns]"))],
                         columns=drawing.openings(opos, opairs, lengths), strict=True)
    out_path = Path(out)
    out_path.write_bytes(stream.read(flush=True) or b"")  # one read: one stream, ending in Rerun's footer
    rec.disconnect()
    return out_path


def needs_drawing(path: Path) -> bool:
    """True for a tigrain recording without its drawn layers (schema 3 and ``record.drawn``
    false); False for anything else the viewer opens as it is (a blueprint, another
    application's recording)."""
    if path.suffix != ".rrd":
        return False
    try:
        run = Run(path, static_only=True)
    except RecordingReadError:
        return False
    except OSError as exc:
        raise UserError(f"cannot read '{path}': {exc}") from None
    has_grains = "/grains/shape" in run.entities()  # a recording without frames has nothing to draw
    return has_grains and run.schema_version >= 3 and not run.scene.get("record.drawn", False)


def draw(path: Path, out: Path) -> Path:
    """The drawn layers of ``path`` written to ``out``, saying so on stderr."""
    print(f"drawing the grains of '{path}' from its exact data ...", file=sys.stderr, flush=True)
    return write_drawn(path, out)


def _checked(item: str) -> Path:
    path = Path(item)
    if not path.exists():
        raise UserError(f"recording '{path}' does not exist")
    if path.is_dir():
        raise UserError(f"'{path}' is a folder; give recordings (.rrd), e.g. '{path}'/*.rrd")
    if path.suffix not in (".rrd", ".rbl"):
        raise UserError(f"'{path}' is not a Rerun file (.rrd)")
    return path


def main(args: argparse.Namespace) -> int:
    paths = [_checked(item) for item in args.run]
    _check_port("--web-port", args.web_port)
    _check_port("--grpc-port", args.grpc_port)
    if args.drawn_to is not None:
        if len(paths) != 1:
            raise UserError("--drawn-to takes one recording")
        path, out = paths[0], Path(args.drawn_to)
        if not out.name.endswith(DRAWN_SUFFIX) or out.resolve() == path.resolve():
            raise UserError(f"--drawn-to '{out}': give a file named *{DRAWN_SUFFIX} (a folder's "
                            f"recordings leave those out), e.g. {path.with_suffix('').name}{DRAWN_SUFFIX}")
        if not needs_drawing(path):
            print(f"'{path}' has its drawn layers already (or is no tigrain recording); nothing written",
                  file=sys.stderr)
            return 0
        draw(path, out)
        print(f"wrote '{out}'; open both: rerun {path} {out}", file=sys.stderr)
        return 0
    if not args.web and not has_display():
        print(no_display_message(paths[0], args.web_port, args.grpc_port), file=sys.stderr)
        return 1
    to_draw = [p for p in paths if needs_drawing(p)]
    folder = tempfile.mkdtemp(prefix="tigrain-view-") if to_draw else None
    try:
        files = [str(p) for p in paths]
        for k, path in enumerate(to_draw):  # numbered: two runs may share a file name
            files.append(str(draw(path, Path(folder) / f"{k}-{path.stem}{DRAWN_SUFFIX}")))
        return _open(args, paths, files)
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def _open(args: argparse.Namespace, paths: list[Path], files: list[str]) -> int:
    if args.web:
        cmd = rerun_command() + [
            "--serve-web", "--bind", "127.0.0.1",
            "--web-viewer-port", str(args.web_port), "--port", str(args.grpc_port), *files,
        ]
        named = ", ".join(f"'{p}'" for p in paths)
        print(f"serving {named} on loopback; open {web_url(args.web_port, args.grpc_port)}", file=sys.stderr, flush=True)
        print("(Ctrl-C stops the server)", file=sys.stderr, flush=True)
        return _serve(cmd)

    return subprocess.call(rerun_command() + files)
