"""What the notebooks in ``analysis/notebooks/`` share: their settings and inputs.

Settings come from the environment so that a notebook runs unchanged headless:
``TIGRAIN_RUNS`` (recordings: a folder, a file, or several joined by ``os.pathsep``;
default ``runs``), ``TIGRAIN_FIGURES`` (where PNGs go; default ``figures/`` beside the
first recording) and ``TIGRAIN_SMOKE=1`` (a shrunken pass, for tests).
"""

from __future__ import annotations

import os
from pathlib import Path


def smoke() -> bool:
    """True when ``TIGRAIN_SMOKE`` asks for the shrunken pass."""
    return os.environ.get("TIGRAIN_SMOKE", "0").lower() not in ("", "0", "false", "no")


def recording_paths(spec: str) -> list[Path]:
    """Recording paths from a folder, a file, or several separated by os.pathsep."""
    from .io import recordings_in

    paths: list[Path] = []
    for item in filter(None, spec.split(os.pathsep)):
        p = Path(item)
        paths += recordings_in(p) if p.is_dir() else [p] if p.is_file() else []
    return paths


def figures_dir(paths: list[Path]) -> Path:
    """``TIGRAIN_FIGURES`` or ``figures/`` beside the first recording, created."""
    out = Path(os.environ.get("TIGRAIN_FIGURES") or paths[0].parent / "figures")
    out.mkdir(parents=True, exist_ok=True)
    return out
