"""``tigrain view RUN.rrd``: open a recording in the Rerun viewer.

The viewer binary ships in the rerun-sdk wheel (what ``python -m rerun`` runs). A native window needs a
display; without one (no DISPLAY / WAYLAND_DISPLAY on Linux) the command says what to do
instead and exits with status 1. ``--web`` serves the recording to a browser through Rerun's
web viewer, bound to 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from urllib.parse import quote

from apps.cli import UserError
from tigrain.io.viewer import has_display  # noqa: F401  (tests reach it as view.has_display)

HELP = "open a recording in the Rerun viewer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", help="recording file (.rrd)")
    parser.add_argument(
        "--web",
        action="store_true",
        help="serve the recording to a browser on 127.0.0.1 instead of opening a native window",
    )
    parser.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer (default 9090)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="gRPC port the web viewer reads from (default 9876)")


def web_url(web_port: int, grpc_port: int) -> str:
    """Browser URL of the web viewer reading the local gRPC server."""
    grpc = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc, safe='')}"


def no_display_message(path: Path, web_port: int, grpc_port: int) -> str:
    return (
        f"tigrain view: cannot open a viewer window: no display (DISPLAY and WAYLAND_DISPLAY are unset).\n"
        f"Instead:\n"
        f"  * copy '{path}' to a machine with a display and run `rerun {path.name}`\n"
        f"    (pip install rerun-sdk==0.41.*), or\n"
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


def main(args: argparse.Namespace) -> int:
    path = Path(args.run)
    if not path.exists():
        raise UserError(f"recording '{path}' does not exist")
    if path.is_dir():
        raise UserError(f"'{path}' is a folder; give one recording (.rrd)")
    if path.suffix not in (".rrd", ".rbl"):
        raise UserError(f"'{path}' is not a Rerun file (.rrd)")
    _check_port("--web-port", args.web_port)
    _check_port("--grpc-port", args.grpc_port)

    if args.web:
        cmd = rerun_command() + [
            "--serve-web", "--bind", "127.0.0.1",
            "--web-viewer-port", str(args.web_port), "--port", str(args.grpc_port), str(path),
        ]
        print(f"serving '{path}' on loopback; open {web_url(args.web_port, args.grpc_port)}", file=sys.stderr, flush=True)
        print("(Ctrl-C stops the server)", file=sys.stderr, flush=True)
        return _serve(cmd)

    if not has_display():
        print(no_display_message(path, args.web_port, args.grpc_port), file=sys.stderr)
        return 1
    return subprocess.call(rerun_command() + [str(path)])
