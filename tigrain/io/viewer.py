"""A live Rerun viewer beside the file: find out whether one can open or listens.

A run streams to a viewer only when asked (``tigrain run --spawn`` / ``--connect``); the
file never waits for it. Rerun's gRPC sink blocks for about 5 s when nothing listens, so
the port is probed first.
"""

from __future__ import annotations

import os
import socket
import sys
import urllib.parse

from ..errors import RecordingError

__all__ = ["VIEWER_PORT", "has_display", "grpc_address", "port_is_open"]

#: Port of a viewer started with ``spawn=True`` (Rerun's default).
VIEWER_PORT = 9876


def has_display(environ: dict[str, str] | None = None) -> bool:
    """Whether a native viewer window can open: on Linux, DISPLAY or WAYLAND_DISPLAY is set
    (in ``environ``, default this process's environment)."""
    env = os.environ if environ is None else environ
    if sys.platform.startswith("linux"):
        return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))
    return True


def grpc_address(url: str) -> tuple[str, int]:
    """(host, port) of a Rerun gRPC URL such as ``rerun+http://127.0.0.1:9876/proxy``."""
    parsed = urllib.parse.urlparse(url)
    if not parsed.scheme.startswith("rerun") or not parsed.hostname:
        raise RecordingError(f"viewer URL '{url}' is not a Rerun gRPC URL like 'rerun+http://127.0.0.1:9876/proxy'")
    default = 443 if parsed.scheme.endswith("https") else VIEWER_PORT
    return parsed.hostname, parsed.port or default


def port_is_open(host: str, port: int, timeout_s: float = 0.5) -> bool:
    """Whether a TCP connection to ``host:port`` succeeds within ``timeout_s`` seconds."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False
