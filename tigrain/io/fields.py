"""Coordination-number and solid-fraction maps of a bed, averaged over frames.

One logic for both ends: the recorder accumulates the maps while a run goes
(``/fields/coordination``, ``/fields/solid_fraction``) and :func:`analysis.fields.grain_maps`
computes them from a recording's frames when the run did not. numpy only.

The container ``[0, width] x [0, height]`` is cut into square cells of side ``cell``, whole
cells across the width. Per frame and cell:

* coordination: mean contacts per grain over the grains whose centroid lies in the cell
  (NaN where no grain is);
* solid fraction: the fraction of ``samples_per_cell^2`` regularly spaced points of the
  cell that lie inside a grain.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MapGrid", "contact_counts", "default_cell", "points_in_convex"]


def contact_counts(pairs: np.ndarray, n: int) -> np.ndarray:
    """Contacts per grain (int64 (n,)) of a frame's contact pairs ((M, 2) body ids; a grain
    end counts for its grain, a boundary end ``>= n`` for nothing)."""
    ij = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ends = ij[ij < n]
    return np.bincount(ends, minlength=n).astype(np.int64)


def default_cell(areas: np.ndarray) -> float:
    """1.5 equivalent grain diameters (from the mean polygon area), m."""
    return 1.5 * 2.0 * math.sqrt(float(np.mean(areas)) / math.pi)


def points_in_convex(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Which of ``pts`` (..., P, 2) lie inside the convex CCW polygon ``poly`` (..., V, 2);
    leading axes broadcast (one polygon and its points a row)."""
    a = poly
    e = np.roll(poly, -1, axis=-2) - a  # (..., V, 2)
    d = pts[..., :, None, :] - a[..., None, :, :]  # (..., P, V, 2)
    cross = e[..., None, :, 0] * d[..., 1] - e[..., None, :, 1] * d[..., 0]
    return np.all(cross >= 0.0, axis=-1)


def _stacked(outlines) -> np.ndarray:
    """Outlines as one (N, V, 2) array; shorter polygons repeat their last vertex (a
    zero-length edge constrains nothing in :func:`points_in_convex`'s test)."""
    if isinstance(outlines, np.ndarray):
        return outlines.reshape(-1, outlines.shape[-2], 2)
    polys = [np.asarray(p, float) for p in outlines]
    if not polys:
        return np.zeros((0, 3, 2))
    v = max(len(p) for p in polys)
    return np.stack([np.concatenate([p, np.repeat(p[-1:], v - len(p), axis=0)])
                     for p in polys])


class MapGrid:
    """Running means of the two maps over the frames added."""

    def __init__(self, width: float, height: float, cell: float, samples_per_cell: int = 8):
        self.height = height
        self.nx = max(1, int(round(width / cell)))
        self.cell = width / self.nx
        # a top row that the bed reaches by less than a quarter of a cell is left out
        self.ny = max(1, int(math.ceil(height / self.cell - 0.25)))
        self.s = int(samples_per_cell)
        step = self.cell / self.s
        self.gx = (np.arange(self.nx * self.s) + 0.5) * step
        self.gy = (np.arange(self.ny * self.s) + 0.5) * step
        self.coord_sum = np.zeros((self.ny, self.nx))
        self.coord_n = np.zeros((self.ny, self.nx))
        self.solid = np.zeros((self.ny, self.nx))
        self.frames = 0
        self.with_counts = False

    @property
    def extent(self) -> np.ndarray:
        """(xmin, xmax, ymin, ymax) of the grid, m."""
        return np.array([0.0, self.nx * self.cell, 0.0, self.ny * self.cell])

    def add(self, outlines, centroids: np.ndarray, counts: np.ndarray | None = None) -> None:
        """One frame: ``outlines`` (a sequence of (V_i, 2) CCW world polygons, or an array
        (N, V, 2)), centroids (N, 2), contacts per grain (N,) or None."""
        if counts is not None:
            ix = np.clip((centroids[:, 0] / self.cell).astype(int), 0, self.nx - 1)
            iy = np.clip((centroids[:, 1] / self.cell).astype(int), 0, self.ny - 1)
            np.add.at(self.coord_sum, (iy, ix), counts)
            np.add.at(self.coord_n, (iy, ix), 1)
            self.with_counts = True
        inside = np.zeros((self.ny * self.s, self.nx * self.s), dtype=bool)
        polys = _stacked(outlines)  # (N, V, 2)
        if len(polys):
            lo, hi = polys.min(axis=1), polys.max(axis=1)  # (N, 2) bounding boxes
            # grid points of each box: gx[i0:i1] x gy[j0:j1] (as np.searchsorted gives)
            i0, i1 = np.searchsorted(self.gx, lo[:, 0]), np.searchsorted(self.gx, hi[:, 0])
            j0, j1 = np.searchsorted(self.gy, lo[:, 1]), np.searchsorted(self.gy, hi[:, 1])
            wi, wj = int(max((i1 - i0).max(), 0)), int(max((j1 - j0).max(), 0))
            if wi > 0 and wj > 0:
                # one window of wj x wi points a polygon, from its box's corner; the points
                # beyond its own box are masked out
                di, dj = np.meshgrid(np.arange(wi), np.arange(wj))
                ii = i0[:, None] + di.ravel()[None, :]  # (N, W)
                jj = j0[:, None] + dj.ravel()[None, :]
                keep = (ii < i1[:, None]) & (jj < j1[:, None])
                pts = np.stack([self.gx[np.minimum(ii, len(self.gx) - 1)],
                                self.gy[np.minimum(jj, len(self.gy) - 1)]], axis=-1)
                hit = keep & points_in_convex(polys, pts)
                inside[jj[hit], ii[hit]] = True
        self.solid += inside.reshape(self.ny, self.s, self.nx, self.s).mean(axis=(1, 3))
        self.frames += 1

    def coordination(self) -> np.ndarray:
        """(ny, nx) mean contacts per grain; NaN where no grain was, or without counts."""
        if not self.with_counts:
            return np.full((self.ny, self.nx), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.coord_n > 0, self.coord_sum / np.maximum(self.coord_n, 1),
                            np.nan)

    def solid_fraction(self) -> np.ndarray:
        """(ny, nx) mean solid fraction over the frames added."""
        return self.solid / max(self.frames, 1)
