"""Seeded generation of a loose, overlap-free packing above the floor."""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ..scene import Scene
from .shapes import centred, draw_grains, polygon_properties


def grain_set(scene: Scene, rng: np.random.Generator, shapes: np.ndarray | None = None,
              ) -> dict:
    """Shapes and mass properties of the scene's grains.

    ``shapes`` (N, V, 2) replaces the seeded draw (CCW convex polygons, any position:
    they are centred on their centroids here). Returns body-frame ``vertices``
    (N, V, 2), ``mass`` (N,), ``inertia`` (N,), the circumradius ``radius`` (N,) and
    ``area`` (N,), SI units.
    """
    g = scene.grains
    if shapes is None:
        verts = draw_grains(rng, g.count, g.r_min, g.r_max, g.r2_ratio, g.shape, g.vertices)
    else:
        shapes = np.asarray(shapes, dtype=np.float64)
        if shapes.shape != (g.count, g.vertices, 2):
            raise ValueError(f"shapes must have shape ({g.count}, {g.vertices}, 2), "
                             f"got {shapes.shape}")
        verts = np.stack([centred(v)[0] for v in shapes])
    t = scene.container.thickness
    area = np.empty(g.count)
    polar = np.empty(g.count)
    for i in range(g.count):
        area[i], _, polar[i] = polygon_properties(verts[i])
    return {
        "vertices": verts,
        "mass": g.density * area * t,
        "inertia": g.density * polar * t,
        "radius": np.linalg.norm(verts, axis=2).max(axis=1),
        "area": area,
    }


def lattice_positions(scene: Scene, radius: np.ndarray, rng: np.random.Generator,
                      ) -> np.ndarray:
    """Grain centres on a jittered square lattice whose cells hold one circumcircle each.

    No two circumcircles overlap, so no two grains do; every circle clears the floor and
    the walls. Raises SceneError (container.height) when the lattice does not fit.
    """
    n = len(radius)
    gap = scene.protocol.fill_gap * scene.grains.r_max
    r = float(radius.max())
    d = 2.0 * r + gap
    width = scene.container.width
    cols = int((width - gap) // d)
    if cols < 1:
        raise SceneError("container.width", width, f"must hold one grain cell of {d:.4g} m")
    rows = -(-n // cols)
    top = gap + rows * d
    if top > 0.9 * scene.container.height:
        raise SceneError("container.height", scene.container.height,
                         f"the loose packing of {n} grains needs {top / 0.9:.3g} m "
                         f"({rows} rows of {cols}); raise container.height")
    idx = np.arange(n)
    col, row = idx % cols, idx // cols
    x0 = gap + (col + 0.5) * d + 0.5 * (width - gap - cols * d)
    y0 = gap + (row + 0.5) * d
    slack = 0.5 * (d - 2.0 * radius) - 0.25 * gap
    jitter = rng.uniform(-1.0, 1.0, (n, 2)) * np.maximum(slack, 0.0)[:, None]
    return np.stack([x0, y0], axis=1) + jitter
