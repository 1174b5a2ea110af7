"""Maps of a bed from a recording: coordination, solid fraction, openings, residual displacement.

The maps of the paper's figures ``sample_contact_density`` (coordination number, solid
fraction, where contacts opened) and ``BC`` (b) (residual vertical displacement of each
grain), read from a recording (``analysis.io.load_run(path)``, or anything with the
reader's interface):

* :func:`field_maps`: the recording's ``/fields`` when the run accumulated them while it
  went, else :func:`grain_maps`, which computes them from the recording's grain frames;
* :func:`openings_map`: the contact openings of the loading, counted per cell and cycle;
* :func:`residual_displacement`: each grain's vertical displacement over the loading.

One logic for both ends of the coordination and solid-fraction maps: the cell grid
:class:`MapGrid` (with :func:`default_cell`, :func:`points_in_convex`) lives with the
recording, :mod:`tigrain.io.fields` (numpy only), and is re-exported here. The figures
that draw these maps are in :mod:`analysis.figures`.
"""

from __future__ import annotations

import math

import numpy as np

from tigrain.io.fields import MapGrid, default_cell, points_in_convex  # re-exported: defined in tigrain.io.fields

from .io import Field

__all__ = [
    "FIELD_NAMES",
    "grain_maps",
    "field_maps",
    "openings_map",
    "residual_displacement",
    # re-exported: defined in tigrain.io.fields
    "MapGrid",
    "default_cell",
    "points_in_convex",
]

#: Field names looked up in ``run.fields()`` before a map is computed from the grain frames.
FIELD_NAMES: dict[str, tuple[str, ...]] = {
    "coordination": ("coordination", "coordination_number"),
    "solid_fraction": ("solid_fraction", "density", "packing_fraction"),
    "residual_displacement": ("residual_displacement", "residual_dy", "displacement_y"),
}


def _polygon_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _loading_frames(t: np.ndarray, max_frames: int | None) -> np.ndarray:
    idx = np.flatnonzero(t >= 0)
    if idx.size == 0:
        idx = np.arange(t.size)
    if max_frames is not None and idx.size > max_frames:
        idx = idx[np.unique(np.linspace(0, idx.size - 1, max_frames).round().astype(int))]
    return idx


def _outlines(verts: np.ndarray, nverts: np.ndarray, pos: np.ndarray, ang: np.ndarray) -> list[np.ndarray]:
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    vx, vy = verts[..., 0], verts[..., 1]
    x = pos[:, 0:1] + c * vx - s * vy
    y = pos[:, 1:2] + s * vx + c * vy
    return [np.stack([x[i, : nverts[i]], y[i, : nverts[i]]], axis=-1) for i in range(len(nverts))]


def _counts_from_segments(segments: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Grain-grain contacts per grain from centroid-to-centroid segments (float32 ends)."""
    count = np.zeros(len(pos), dtype=np.int64)
    if len(segments) == 0:
        return count
    ends = segments.reshape(-1, 2)
    d2 = ((ends[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    np.add.at(count, np.argmin(d2, axis=1), 1)
    return count


def grain_maps(run, cell: float | None = None, max_frames: int | None = None,
               samples_per_cell: int = 8) -> dict[str, Field]:
    """Coordination and solid-fraction maps, averaged over the frames of the loading phase.

    Used when the recording has no ``/fields``. The container ``[0, width] x [0, top]`` (top:
    highest grain vertex over the frames used) is cut into square cells of side ``cell``
    (default 1.5 equivalent grain diameters, from the polygon areas), whole cells across
    the width. In each cell and frame:

    * ``coordination``: mean contacts per grain over the grains whose centroid is in the
      cell (grain and boundary contacts: counted from ``/contacts/pairs``, or the per-grain
      ``contact_count`` of ``/grains/pose`` in an older recording; else grain-grain contacts
      from the ``/world/contacts`` segments); NaN where no grain is;
    * ``solid_fraction``: the fraction of ``samples_per_cell^2`` regularly spaced points of
      the cell that lie inside a grain.

    Both are then averaged over the frames at ``t >= 0`` (all frames if none),
    ``max_frames`` of them evenly spaced when given. Returns ``{"coordination": Field,
    "solid_fraction": Field}`` (:class:`analysis.io.Field`, static, row 0 at the bottom).
    """
    t, pos, ang = run.grain_frames()
    if len(t) == 0:
        raise ValueError("the recording has no grain frames (/grains/pose)")
    verts, nverts = run.grain_shapes()
    width = float(run.geometry()["container_width"])
    idx = _loading_frames(np.asarray(t), max_frames)
    areas = np.array([_polygon_area(verts[i, : nverts[i]]) for i in range(len(nverts))])
    if cell is None:
        cell = default_cell(areas)
    outlines_by_frame = [_outlines(verts, nverts, pos[k], ang[k]) for k in idx]
    top = max(float(o[:, 1].max()) for frame in outlines_by_frame for o in frame)
    grid = MapGrid(width, top, cell, samples_per_cell)

    counts = None
    try:
        tc, cc = run.grain_contact_counts()
        if len(tc) == len(t):
            counts = np.asarray(cc)
    except KeyError:
        counts = None
    segments = None
    if counts is None:
        try:
            ts, segments = run.contact_frames()
            if len(ts) != len(t):
                segments = None
        except KeyError:
            segments = None

    for k, frame in zip(idx, outlines_by_frame):
        p = pos[k]
        if counts is not None:
            ck = counts[k]
        elif segments is not None:
            ck = _counts_from_segments(np.asarray(segments[k]), p)
        else:
            ck = None
        grid.add(frame, p, ck)
    coord, extent = grid.coordination(), grid.extent
    solid = grid.solid_fraction()
    return {
        "coordination": Field("coordination", coord, extent, None, "contacts per grain"),
        "solid_fraction": Field("solid_fraction", solid, extent, None, "1"),
    }


def _recorded_field(run, kind: str) -> Field | None:
    try:
        fields = run.fields()
    except (KeyError, ValueError):
        return None
    for name in FIELD_NAMES[kind]:
        if name in fields:
            return fields[name]
    return None


def _static_values(field: Field) -> np.ndarray:
    """A field's map: itself if static, else the mean over its times ``t >= 0``."""
    v = np.asarray(field.values, dtype=np.float64)
    if v.ndim == 3:
        t = np.asarray(field.t) if field.t is not None else np.zeros(len(v))
        keep = t >= 0 if np.any(t >= 0) else np.ones(len(v), dtype=bool)
        v = np.nanmean(v[keep], axis=0)
    return v


def field_maps(run, **grain_maps_kw) -> tuple[dict[str, Field], str]:
    """``({"coordination": Field, "solid_fraction": Field}, source)``: the maps to draw.

    The recording's ``/fields`` when it has them (a field logged at several times is
    averaged over ``t >= 0``), else :func:`grain_maps` (keyword arguments go there).
    Every returned field is static (``values`` of shape (ny, nx)); ``source`` says where
    the maps came from.
    """
    maps: dict[str, Field] = {}
    for kind in ("coordination", "solid_fraction"):
        rec = _recorded_field(run, kind)
        if rec is not None:
            maps[kind] = Field(kind, _static_values(rec), np.asarray(rec.extent), None, rec.unit)
    if len(maps) == 2:
        return maps, "recorded fields"
    computed = grain_maps(run, **grain_maps_kw)
    for kind in ("coordination", "solid_fraction"):
        maps.setdefault(kind, computed[kind])
    return maps, "computed from the grain frames (mean over the loading phase)"


def openings_map(run, cell: float | None = None) -> tuple[Field | None, int]:
    """Where contacts opened during the loading: openings per cell (and per cycle).

    The openings at ``t >= 0`` (``run.openings()``) are counted in square cells of side
    ``cell`` (m; default 1.5 equivalent grain diameters, from the mean polygon area), whole
    cells across the container's width, rows up to the highest opening; the counts are
    divided by the cycles of the loading (``t_max f``) when the scene has a load frequency.

    Returns ``(field, count)``: ``field`` a static :class:`analysis.io.Field`
    ``"openings"`` (row 0 at the bottom, ``extent`` in m, ``unit`` ``"openings per cell"``
    or ``"openings per cell per cycle"``), None when no contact opened at ``t >= 0``;
    ``count`` the openings at ``t >= 0``.
    """
    t, p, _ = run.openings()
    width = float(run.geometry()["container_width"])
    if cell is None:
        verts, nverts = run.grain_shapes()
        area = np.mean([_polygon_area(verts[i, : nverts[i]]) for i in range(len(nverts))])
        cell = 1.5 * 2.0 * math.sqrt(area / math.pi)
    nx = max(1, int(round(width / cell)))
    cell = width / nx
    keep = t >= 0
    p = p[keep]
    count = int(keep.sum())
    if p.size == 0:
        return None, count
    f = dict(getattr(run, "scene", {}) or {}).get("load.frequency")
    cycles = (t[keep].max() * float(f)) if f else None
    ny = max(1, int(math.ceil(p[:, 1].max() / cell)))
    H, _, _ = np.histogram2d(p[:, 1], p[:, 0], bins=(ny, nx), range=((0, ny * cell), (0, nx * cell)))
    unit = "openings per cell"
    if cycles:
        H = H / max(cycles, 1e-12)
        unit += " per cycle"
    extent = np.array([0.0, nx * cell, 0.0, ny * cell])
    return Field("openings", H, extent, None, unit), count

def residual_displacement(run) -> tuple[list[np.ndarray], np.ndarray, tuple[float, float]]:
    """Residual vertical displacement of each grain over the loading phase.

    ``(outlines, dy, (t0, t1))``: the grain outlines (m) of the last frame, ``dy = y(last) -
    y(first)`` per grain in m (up positive), where the first frame is the first at ``t >= 0``
    (the load start; the first frame of all if none), and the two times.
    """
    t, pos, ang = run.grain_frames()
    if len(t) == 0:
        raise ValueError("the recording has no grain frames (/grains/pose)")
    t = np.asarray(t)
    k0 = int(np.argmax(t >= 0)) if np.any(t >= 0) else 0
    verts, nverts = run.grain_shapes()
    outlines = _outlines(verts, nverts, pos[-1], ang[-1])
    return outlines, pos[-1, :, 1] - pos[k0, :, 1], (float(t[k0]), float(t[-1]))
