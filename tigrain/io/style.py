"""How a recording looks: colours, the grains' outlines in the world, the viewer's blueprint.

Drawn geometry (``/world/**``) is for the viewer only (float32, made by
:mod:`tigrain.io.drawing`); the exact values live in other entities (``docs/recording.md``).
Rerun's 2D views draw y downwards: the recorder flips ``/world`` for the view only (schemas 1
and 2 also flipped ``/contacts/openings``, which held the openings' points).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun.blueprint as rrb

from .schema import (APPLICATION_ID, PATH_CONTACT_SERIES, PATH_CYCLES, PATH_FIELDS, PATH_LOG,
                     PATH_OPENINGS, PATH_SCENE, PATH_STATUS, SAMPLE_PATHS, TIMELINE_TIME)

__all__ = ["COLOR_WALL", "COLOR_SYMMETRY", "COLOR_SLEEPER", "COLOR_CONTACT", "COLOR_GRAIN",
           "COLOR_OPEN_GRAIN", "COLOR_OPEN_BOUNDARY", "colormap_viridis",
           "colors_by_contact_count", "dashed_segments", "grain_outlines_world",
           "make_blueprint", "save_blueprint"]

# Colours (RGB, uint8).
COLOR_WALL = (200, 200, 200)
COLOR_SYMMETRY = (90, 160, 255)
COLOR_SLEEPER = (230, 120, 40)
COLOR_CONTACT = (255, 80, 80)
COLOR_GRAIN = (215, 190, 140)
COLOR_OPEN_GRAIN = (255, 60, 200)
COLOR_OPEN_BOUNDARY = (60, 220, 255)

# Viridis, sampled at 9 evenly spaced points (linear interpolation in between).
_VIRIDIS = np.array(
    [
        [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
        [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37],
    ],
    dtype=np.float64,
)
# Contact-count palette: 0 (rattler) grey, then increasingly warm colours; >= 6 the last.
_CONTACT_PALETTE = np.array(
    [
        [120, 120, 120], [70, 110, 200], [60, 170, 220], [80, 190, 120],
        [230, 200, 60], [240, 130, 40], [220, 50, 50],
    ],
    dtype=np.uint8,
)


def grain_outlines_world(
    grain_vertices: np.ndarray, grain_nverts: np.ndarray, grain_pos: np.ndarray, grain_angle: np.ndarray
) -> np.ndarray:
    """World-frame vertices ``pos + R(angle) @ v``, float64, shape (N, V, 2) (padding kept)."""
    c = np.cos(grain_angle)[:, None]
    s = np.sin(grain_angle)[:, None]
    vx = grain_vertices[..., 0]
    vy = grain_vertices[..., 1]
    x = grain_pos[:, 0:1] + c * vx - s * vy
    y = grain_pos[:, 1:2] + s * vx + c * vy
    return np.stack([x, y], axis=-1)


def colormap_viridis(u: np.ndarray) -> np.ndarray:
    """Viridis RGB (uint8, shape (n, 3)) for values ``u`` in [0, 1] (clipped; NaN -> grey)."""
    u = np.asarray(u, dtype=np.float64)
    bad = ~np.isfinite(u)
    x = np.clip(np.where(bad, 0.0, u), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(np.floor(x).astype(int), len(_VIRIDIS) - 2)
    f = (x - i)[:, None]
    rgb = _VIRIDIS[i] * (1.0 - f) + _VIRIDIS[i + 1] * f
    rgb[bad] = 128.0
    return np.rint(rgb).astype(np.uint8)


def colors_by_contact_count(count: np.ndarray) -> np.ndarray:
    """Discrete palette RGB (uint8, (n, 3)) for contact counts (0 grey, >= 6 red)."""
    k = np.clip(np.asarray(count).astype(np.int64), 0, len(_CONTACT_PALETTE) - 1)
    return _CONTACT_PALETTE[k]


def dashed_segments(p0: tuple[float, float], p1: tuple[float, float], n_dashes: int = 24) -> list[np.ndarray]:
    """Split the segment p0-p1 into ``n_dashes`` dashes (each drawn over half its slot)."""
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    s = np.linspace(0.0, 1.0, n_dashes + 1)
    return [np.stack([a + (b - a) * s[k], a + (b - a) * (s[k] + 0.5 * (s[k + 1] - s[k]))]) for k in range(n_dashes)]


def make_blueprint() -> rrb.Blueprint:
    """The viewer layout for every tigrain recording (the one definition; assets/blueprint.rbl is built from it).

    Left: the layer (``/world/**``, and ``/contacts/openings`` for a recording of schema 1 or 2)
    above tabs with the log, the scene,
    the run status and the fields. Right: settlement, force, acceleration, contact counts on
    ``time`` and the per-cycle values. The time panel starts on the ``time`` timeline.
    """
    layer = rrb.Spatial2DView(
        name="Layer",
        origin="/",
        contents=["+ /world/**", f"+ {PATH_OPENINGS}"],
    )
    text_tabs = rrb.Tabs(
        rrb.TextLogView(name="Log", origin=PATH_LOG),
        rrb.TextDocumentView(name="Scene", origin=PATH_SCENE),
        rrb.TextDocumentView(name="Status", origin=PATH_STATUS),
        rrb.TensorView(name="Fields", origin=PATH_FIELDS),
    )
    left = rrb.Vertical(layer, text_tabs, row_shares=[3, 1])
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="Settlement h [m]", origin=SAMPLE_PATHS["settlement"]),
        rrb.TimeSeriesView(name="Force F [N]", origin=SAMPLE_PATHS["force"]),
        rrb.TimeSeriesView(name="Acceleration [m/s2]", origin=SAMPLE_PATHS["sleeper_a"]),
        rrb.TimeSeriesView(
            name="Contacts",
            origin=PATH_CONTACT_SERIES,
            contents=["+ /contacts/count", "+ /contacts/permanent", "+ /contacts/boundary_count"],
        ),
        rrb.TimeSeriesView(name="Per cycle (timeline: cycle)", origin=PATH_CYCLES),
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, plots, column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE_TIME),
        collapse_panels=False,
    )


def save_blueprint(path: str | os.PathLike[str]) -> Path:
    """Write :func:`make_blueprint` to an ``.rbl`` file for application ``tigrain``."""
    p = Path(path)
    make_blueprint().save(APPLICATION_ID, str(p))
    return p
