"""Taichi kernels that evaluate the geometry funcs on numpy batches (tests only)."""

import numpy as np
import taichi as ti

from tigrain import runtime
from tigrain.physics.geometry import overlap_polygon_halfplane, overlap_polygon_polygon

runtime.init()
_cache = {}


def polygon_polygon(P: np.ndarray, Q: np.ndarray, cq: np.ndarray,
                    screen: bool = True) -> np.ndarray:
    """Rows (area, nx, ny, ox, oy, segment, depth, gx, gy) for batches P (B,V,2), Q (B,W,2),
    cq (B,2); (gx, gy) is the overlap centroid. ``screen=False`` clips every edge. The
    screen's scale is the two polygons' squared circumradii about their centroids."""
    B, V, _ = P.shape
    W = Q.shape[1]
    key = ("pp", V, W, screen)
    if key not in _cache:
        @ti.kernel
        def k(P: ti.types.ndarray(), Q: ti.types.ndarray(), cq: ti.types.ndarray(),
              reach2: ti.types.ndarray(), out: ti.types.ndarray()):
            for b in range(P.shape[0]):
                Pm = ti.Matrix.zero(float, V, 2)
                Qm = ti.Matrix.zero(float, W, 2)
                for v in ti.static(range(V)):
                    Pm[v, 0] = P[b, v, 0]
                    Pm[v, 1] = P[b, v, 1]
                for w in ti.static(range(W)):
                    Qm[w, 0] = Q[b, w, 0]
                    Qm[w, 1] = Q[b, w, 1]
                a, n, o, g, seg, depth = overlap_polygon_polygon(
                    Pm, Qm, ti.math.vec2(cq[b, 0], cq[b, 1]), reach2[b], screen)
                out[b, 0] = a
                out[b, 1] = n[0]
                out[b, 2] = n[1]
                out[b, 3] = o[0]
                out[b, 4] = o[1]
                out[b, 5] = seg
                out[b, 6] = depth
                out[b, 7] = g[0]
                out[b, 8] = g[1]
        _cache[key] = k
    out = np.zeros((B, 9))
    reach2 = ((P ** 2).sum(axis=2).max(axis=1)
              + ((Q - cq[:, None, :]) ** 2).sum(axis=2).max(axis=1))
    _cache[key](np.ascontiguousarray(P, float), np.ascontiguousarray(Q, float),
                np.ascontiguousarray(cq, float), np.ascontiguousarray(reach2, float), out)
    return out


def polygon_halfplane(P: np.ndarray, wall_n: np.ndarray, wall_c: np.ndarray) -> np.ndarray:
    """Rows (area, ox, oy, segment, depth, gx, gy) for P (B,V,2) against dot(n, p) >= c."""
    B, V, _ = P.shape
    key = ("ph", V)
    if key not in _cache:
        @ti.kernel
        def k(P: ti.types.ndarray(), wn: ti.types.ndarray(), wc: ti.types.ndarray(),
              out: ti.types.ndarray()):
            for b in range(P.shape[0]):
                Pm = ti.Matrix.zero(float, V, 2)
                for v in ti.static(range(V)):
                    Pm[v, 0] = P[b, v, 0]
                    Pm[v, 1] = P[b, v, 1]
                a, o, g, seg, depth = overlap_polygon_halfplane(
                    Pm, ti.math.vec2(wn[b, 0], wn[b, 1]), wc[b])
                out[b, 0] = a
                out[b, 1] = o[0]
                out[b, 2] = o[1]
                out[b, 3] = seg
                out[b, 4] = depth
                out[b, 5] = g[0]
                out[b, 6] = g[1]
        _cache[key] = k
    out = np.zeros((B, 7))
    _cache[key](np.ascontiguousarray(P, float), np.ascontiguousarray(wall_n, float),
                np.ascontiguousarray(wall_c, float), out)
    return out
