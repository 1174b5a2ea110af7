"""What the viewer draws of a run, made from the run's exact data.

A recording keeps the exact data: the grains' body shapes (``/grains/shape``), their poses a
frame (``/grains/pose``), the contacts a frame (``/contacts/pairs``), the sleeper's height
(``/world/sleeper`` ``y``) and the contact openings (``/contacts/openings``). Everything the
viewer draws is computed from them, by :class:`Drawing` alone: the grains' float32 outlines
(``/world/grains``), the contact network (``/world/contacts``, centroid to centroid), the
sleeper's box and the openings' points (``/world/openings``). The recorder streams these
drawn layers to a live viewer, and into the file only with ``record.drawn = true``;
``tigrain view`` makes them afterwards from a recording (:func:`apps.view.write_drawn`), as a
second file with the same recording id, which the viewer merges with the first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from .fields import contact_counts
from .schema import PATH_CONTACTS, PATH_GRAINS, PATH_SLEEPER
from .style import (COLOR_CONTACT, COLOR_GRAIN, COLOR_OPEN_BOUNDARY, COLOR_OPEN_GRAIN,
                    COLOR_SLEEPER, colormap_viridis, colors_by_contact_count,
                    grain_outlines_world)

__all__ = ["Drawing", "sleeper_size"]


def sleeper_size(container_width: float, container_height: float,
                 width: float | None = None, height: float | None = None) -> tuple[float, float]:
    """The sleeper's drawn size, m: as given, else the container's width and 5 % of its height."""
    return (float(container_width) if width is None else float(width),
            0.05 * float(container_height) if height is None else float(height))


class Drawing:
    """Draws frames and openings of one run: the one place where the drawn layers are made.

    ``vertices`` (N, V, 2) body-frame polygons, ``nverts`` (N,) their vertex counts,
    ``sleeper_size`` (width, height) m. Colours of the grains: by the frame's ``value``
    through viridis over the range of every value drawn so far (it only widens, so colours
    compare across frames; :attr:`value_range` carries it over a resumed run), else by
    contacts per grain, else sand.
    """

    def __init__(self, vertices: np.ndarray, nverts: np.ndarray, sleeper_size: tuple[float, float]):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.nverts = np.asarray(nverts, dtype=np.int64)
        self.n = int(len(self.nverts))
        self.sleeper_size = (float(sleeper_size[0]), float(sleeper_size[1]))
        self.uniform = int(self.nverts[0]) if self.n and np.all(self.nverts == self.nverts[0]) else None
        self.value_range: tuple[float, float] | None = None

    def _colors(self, value: np.ndarray | None, count: np.ndarray | None) -> np.ndarray:
        if value is not None:
            finite = value[np.isfinite(value)]
            if finite.size:
                lo, hi = float(finite.min()), float(finite.max())
                if self.value_range is not None:
                    lo, hi = min(lo, self.value_range[0]), max(hi, self.value_range[1])
                self.value_range = (lo, hi)
            lo, hi = self.value_range if self.value_range is not None else (0.0, 1.0)
            span = hi - lo if hi > lo else 1.0
            return colormap_viridis((value - lo) / span)
        if count is not None:
            return colors_by_contact_count(count)
        return np.tile(np.array(COLOR_GRAIN, dtype=np.uint8), (self.n, 1))

    def outlines(self, pos: np.ndarray, angle: np.ndarray) -> Any:
        """Closed outlines (first vertex repeated) of every grain: one (N, k + 1, 2) array when
        all grains have k vertices, else a list of (nv + 1, 2) arrays (float64; Rerun stores
        them as float32)."""
        world = grain_outlines_world(self.vertices, self.nverts, pos, angle)
        if self.uniform is not None:
            k = self.uniform
            return np.concatenate([world[:, :k], world[:, :1]], axis=1)
        return [np.vstack([world[i, : self.nverts[i]], world[i, :1]]) for i in range(self.n)]

    def frame(self, pos: np.ndarray, angle: np.ndarray, sleeper_y: float | None = None,
              value: np.ndarray | None = None, pairs: np.ndarray | None = None,
              count: np.ndarray | None = None) -> list[tuple[str, tuple[Any, ...]]]:
        """The drawn entities of one frame, ``[(path, archetypes), ...]``.

        ``pairs`` (M, 2) body ids: the grain-grain ones are drawn centroid to centroid, and
        they give the contacts per grain when ``count`` is None.
        """
        if count is None and pairs is not None:
            count = contact_counts(pairs, self.n)
        out: list[tuple[str, tuple[Any, ...]]] = [(PATH_GRAINS, (rr.LineStrips2D(
            self.outlines(pos, angle), colors=self._colors(value, count),
            class_ids=np.arange(self.n) if self.n < 65536 else None),))]
        if sleeper_y is not None:
            sw, sh = self.sleeper_size
            out.append((PATH_SLEEPER, (rr.Boxes2D(mins=[[0.0, float(sleeper_y)]], sizes=[[sw, sh]],
                                                  colors=[COLOR_SLEEPER], labels=["sleeper"]),)))
        if pairs is not None:
            ij = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            grain = ij[(ij[:, 0] < self.n) & (ij[:, 1] < self.n)]
            seg = np.stack([pos[grain[:, 0]], pos[grain[:, 1]]], axis=1)
            out.append((PATH_CONTACTS, (rr.LineStrips2D(seg, colors=[COLOR_CONTACT] * len(seg)),)))
        return out

    def openings(self, pos: np.ndarray, pairs: np.ndarray, lengths: np.ndarray) -> list[Any]:
        """Points2D columns of openings (magenta grain-grain, cyan grain-boundary), partitioned
        into rows of ``lengths`` points, for ``send_columns`` at ``/world/openings``."""
        boundary = np.any(np.asarray(pairs).reshape(-1, 2) >= self.n, axis=1)
        colors = np.where(boundary[:, None], np.array(COLOR_OPEN_BOUNDARY, np.uint8),
                          np.array(COLOR_OPEN_GRAIN, np.uint8))
        radii = np.full(len(boundary), rr.Radius.ui_points(4.0), dtype=np.float32)
        points = rr.Points2D.columns(positions=np.asarray(pos).astype(np.float32), colors=colors,
                                     radii=radii)
        return list(points.partition(np.asarray(lengths)))
