"""Grain shapes: builders of convex polygons and their exact mass properties.

A shape builder takes ``(r1, r2, theta, n_vertices)`` and returns the ``(n, 2)`` vertices
of a convex polygon in counter-clockwise order. The paper's grain (its figure is missing)
is read as the hexagon inscribed in the ellipse of semi-axes ``r1``, ``r2`` rotated by
``theta`` (docs/paper.md); other readings register in :data:`SHAPES`.

Vertices are stored in the body frame, centred on the polygon's centroid (shoelace
formulas), so that the pose (x, y, angle) rebuilds the outline exactly.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

ShapeBuilder = Callable[[float, float, float, int], np.ndarray]


def ellipse_hexagon(r1: float, r2: float, theta: float, n_vertices: int = 6) -> np.ndarray:
    """Vertices ``R(theta) (r1 cos(2 pi k / n), r2 sin(2 pi k / n))``, k = 0..n-1 (CCW)."""
    k = np.arange(n_vertices)
    phi = 2.0 * np.pi * k / n_vertices
    local = np.stack([r1 * np.cos(phi), r2 * np.sin(phi)], axis=1)
    c, s = np.cos(theta), np.sin(theta)
    return local @ np.array([[c, s], [-s, c]])


def regular_polygon(r1: float, r2: float, theta: float, n_vertices: int = 6) -> np.ndarray:
    """Regular polygon of circumradius ``r1`` (``r2`` unused), rotated by ``theta``."""
    return ellipse_hexagon(r1, r1, theta, n_vertices)


SHAPES: dict[str, ShapeBuilder] = {
    "ellipse_hexagon": ellipse_hexagon,
    "regular": regular_polygon,
}


def polygon_properties(vertices: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Exact area (m2), centroid (2,) and polar second moment of area about the centroid (m4).

    Shoelace formulas for a simple polygon with CCW vertices; the mass is ``rho t area``
    and the moment of inertia ``rho t polar``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    if area <= 0:
        raise ValueError("polygon vertices must be counter-clockwise with positive area")
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    ixx = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0  # about the origin
    iyy = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0
    polar = ixx + iyy - area * (cx * cx + cy * cy)  # parallel-axis theorem
    return float(area), np.array([cx, cy]), float(polar)


def is_convex(vertices: np.ndarray) -> bool:
    """True when every turn of the CCW outline is to the left (strictly convex)."""
    v = np.asarray(vertices)
    e = np.roll(v, -1, axis=0) - v
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    return bool(np.all(turn > 0))


def centred(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (body-frame vertices centred on the centroid, the centroid)."""
    _, c, _ = polygon_properties(vertices)
    return np.asarray(vertices) - c, c


def draw_grains(rng: np.random.Generator, count: int, r_min: float, r_max: float,
                r2_ratio: tuple[float, float], shape: str = "ellipse_hexagon",
                n_vertices: int = 6) -> np.ndarray:
    """Seeded shapes: ``r1 ~ U[r_min, r_max]``, ``r2 ~ U[lo r1, hi r1]``, ``theta ~ U[0, 2 pi]``.

    Returns body-frame vertices, shape ``(count, n_vertices, 2)``, each centred on its
    centroid.
    """
    builder = SHAPES[shape]
    r1 = rng.uniform(r_min, r_max, count)
    r2 = r1 * rng.uniform(r2_ratio[0], r2_ratio[1], count)
    theta = rng.uniform(0.0, 2.0 * np.pi, count)
    out = np.empty((count, n_vertices, 2))
    for i in range(count):
        out[i], _ = centred(builder(r1[i], r2[i], theta[i], n_vertices))
        if not is_convex(out[i]):
            raise ValueError(f"shape builder {shape!r} gave a non-convex polygon")
    return out


def pad_vertices(vertices: np.ndarray, n_vertices: int) -> np.ndarray:
    """A convex polygon with fewer vertices than the compile-time bound, padded to it.

    Extra vertices are inserted at the midpoints of the longest edges: the outline (and so
    area, centroid, inertia and every contact) is unchanged, and no edge is degenerate.
    """
    v = [np.asarray(p, dtype=np.float64) for p in vertices]
    if len(v) > n_vertices:
        raise ValueError(f"polygon has {len(v)} vertices, more than the bound {n_vertices}")
    while len(v) < n_vertices:
        lengths = [np.linalg.norm(v[(k + 1) % len(v)] - v[k]) for k in range(len(v))]
        k = int(np.argmax(lengths))
        v.insert(k + 1, 0.5 * (v[k] + v[(k + 1) % len(v)]))
    return np.array(v)
