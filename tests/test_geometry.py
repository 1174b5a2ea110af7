"""Contact geometry of convex polygons against numpy oracles, edge cases and continuity.

The Taichi funcs of ``tigrain.physics.geometry`` are evaluated on batches through
``geometry_harness``; the oracle (``oracles``) clips with Sutherland-Hodgman and finds the
crossing points by brute force over all edge pairs. Coordinates are relative to P's
centroid, as in the engine. Mass properties of ``tigrain.physics.shapes`` are checked against
closed forms.
"""

import math

import numpy as np
import pytest

import geometry_harness as gh
import oracles
from conftest import rectangle
from tigrain.physics.shapes import centred, ellipse_hexagon, pad_vertices, polygon_properties

R5 = 5e-3  # m, the default grain size


def random_hexagon(rng, r_min=R5, r_max=2 * R5):
    r1 = rng.uniform(r_min, r_max)
    r2 = r1 * rng.uniform(0.25, 0.75)
    return centred(ellipse_hexagon(r1, r2, rng.uniform(0, 2 * np.pi)))[0]


def random_pairs(seed, count):
    """P centred on the origin, Q centred at cq, circumcircles overlapping."""
    rng = np.random.default_rng(seed)
    P, Q, C = [], [], []
    for _ in range(count):
        p, q = random_hexagon(rng), random_hexagon(rng)
        rp, rq = np.linalg.norm(p, axis=1).max(), np.linalg.norm(q, axis=1).max()
        phi = rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(0.05, 1.0) * (rp + rq)
        cq = dist * np.array([np.cos(phi), np.sin(phi)])
        P.append(p)
        Q.append(q + cq)
        C.append(cq)
    return np.array(P), np.array(Q), np.array(C)


def oracle_rows(P, Q, C):
    """(area, n crossing points, normal, point, depth) of the oracle for every pair."""
    out = []
    for p, q, c in zip(P, Q, C):
        area, n, o, depth = oracles.contact_frame(p, q, c)
        out.append((area, len(oracles.crossing_points(p, q)), n, o, depth))
    return out


def test_polygon_polygon_matches_clipping_oracle_on_random_hexagon_pairs():
    P, Q, C = random_pairs(seed=11, count=2000)
    got = gh.polygon_polygon(P, Q, C)
    ref = oracle_rows(P, Q, C)
    scale = R5 * R5  # m2
    n_contact = n_frame = 0
    for k, (area, n_pts, normal, point, depth) in enumerate(ref):
        a = got[k, 0]
        # overlap area: absolute 1e-12 of a grain's area (relative 1e-12 of any real overlap)
        assert abs(a - area) <= 1e-12 * scale + 1e-12 * area, (k, a, area)
        if area > 1e-9 * scale:
            n_contact += 1
            assert a > 0
        if area > 1e-9 * scale and n_pts == 2:
            n_frame += 1
            np.testing.assert_allclose(got[k, 1:3], normal, atol=1e-9)
            np.testing.assert_allclose(got[k, 3:5], point, atol=1e-12)
            assert got[k, 6] == pytest.approx(depth, rel=1e-9, abs=1e-15)
            assert got[k, 6] == pytest.approx(a / got[k, 5], rel=1e-12)
        if area > 1e-6 * scale:
            # overlap centroid (the default force point) against the clipped polygon's
            centroid = polygon_properties(oracles.clip_polygon(P[k], Q[k]))[1]
            np.testing.assert_allclose(got[k, 7:9], centroid, atol=1e-12)
        assert np.all(np.isfinite(got[k])), k
    # the sample covers the generic case well
    assert n_contact > 1000 and n_frame > 900


def touching_pairs(seed, count):
    """P at the origin and Q's vertex deepest along the outward normal of one of P's
    edges placed at a random point of that edge, then moved out by a gap g, from -1e-5 m
    (an overlap) to +1e-9 m, zero and picometres included: the regime of the engine's
    contacts, where pieces of the two outlines meet at rounding level."""
    rng = np.random.default_rng(seed)
    gaps = np.array([-1e-5, -1e-6, -1e-7, -1e-9, -1e-12, 0.0, 1e-12, 1e-9])
    P, Q, C = [], [], []
    for k in range(count):
        p, q = random_hexagon(rng), random_hexagon(rng)
        e = rng.integers(6)
        edge = p[(e + 1) % 6] - p[e]
        n = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)  # outward (CCW)
        at = p[e] + rng.uniform(0.05, 0.95) * edge
        cq = at - q[np.argmin(q @ n)] + gaps[k % len(gaps)] * n
        P.append(p)
        Q.append(q + cq)
        C.append(cq)
    return np.array(P), np.array(Q), np.array(C)


def test_the_edge_screen_changes_no_result_to_the_bit():
    """The side-value screen skips only clips that come out empty: every output, on
    random, deep, touching and degenerate pairs, has the same bits with and without it."""
    sets = [random_pairs(seed=21, count=1000), touching_pairs(seed=22, count=2000)]
    rng = np.random.default_rng(23)
    P = np.array([random_hexagon(rng) for _ in range(200)])
    C = rng.normal(size=(200, 2)) * 0.5e-3
    sets.append((P, P[::-1] + C[:, None], C))  # deep overlaps
    # degenerate: rectangles with collinear edges, a vertex on a vertex, on an edge
    a = 4e-3
    rect = rectangle(2 * a, 2 * a, 6)
    diamond = np.array([[0.0, -a], [a / 2, -a / 2], [a, 0.0], [0.0, a], [-a / 2, a / 2],
                        [-a, 0.0]])
    shifts = np.array([[2 * a - 1e-6, 0.0], [2 * a, 0.0], [2 * a, 2 * a], [a, 2 * a],
                       [2 * a - 1e-12, 1e-3], [0.3 * a, 2 * a - 1e-9], [2 * a, a]])
    sets.append((np.repeat(rect[None], len(shifts), 0), rect[None] + shifts[:, None],
                 shifts))
    sets.append((np.repeat(rect[None], len(shifts), 0), diamond[None] + shifts[:, None],
                 shifts))
    contacts = 0
    for P, Q, C in sets:
        screened = gh.polygon_polygon(P, Q, C)
        clipped = gh.polygon_polygon(P, Q, C, screen=False)
        assert np.array_equal(screened, clipped)
        contacts += int((clipped[:, 0] > 0).sum())
    assert contacts > 1500


def test_no_overlap_gives_no_contact():
    P, Q, C = random_pairs(seed=12, count=200)
    # push Q beyond the sum of circumradii: never a contact
    rp = np.linalg.norm(P, axis=2).max(axis=1)
    rq = np.linalg.norm(Q - C[:, None], axis=2).max(axis=1)
    far = C / np.linalg.norm(C, axis=1)[:, None] * (rp + rq + 1e-6)[:, None]
    got = gh.polygon_polygon(P, Q - C[:, None] + far[:, None], far)
    assert np.all(got[:, 0] <= 0.0)
    assert np.all(np.isfinite(got))


def test_swapping_p_and_q_gives_same_area_and_opposite_normal():
    P, Q, C = random_pairs(seed=13, count=500)
    ab = gh.polygon_polygon(P, Q, C)
    # Q's frame: coordinates relative to Q's centroid
    ba = gh.polygon_polygon(Q - C[:, None], P - C[:, None], -C)
    ref = oracle_rows(P, Q, C)
    checked = 0
    for k, (area, n_pts, *_rest) in enumerate(ref):
        assert ba[k, 0] == pytest.approx(ab[k, 0], rel=1e-12, abs=1e-12 * R5 * R5)
        if area > 1e-9 * R5 * R5 and n_pts == 2:
            checked += 1
            np.testing.assert_allclose(ba[k, 1:3], -ab[k, 1:3], atol=1e-9)
            np.testing.assert_allclose(ba[k, 3:5] + C[k], ab[k, 3:5], atol=1e-15)
            assert ba[k, 6] == pytest.approx(ab[k, 6], rel=1e-9)
    assert checked > 200


def test_polygon_halfplane_matches_clipping():
    rng = np.random.default_rng(14)
    B = 1000
    P = np.array([random_hexagon(rng) for _ in range(B)])
    ang = rng.uniform(0, 2 * np.pi, B)
    wall_n = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    reach = np.einsum("bvi,bi->bv", P, wall_n).max(axis=1)
    wall_c = reach * rng.uniform(-0.5, 1.2, B)  # some deep, some shallow, some apart
    got = gh.polygon_halfplane(P, wall_n, wall_c)
    big = 1.0  # m: a square that stands for the half-plane dot(n, p) >= c
    contacts = 0
    for k in range(B):
        n, c = wall_n[k], wall_c[k]
        t = np.array([-n[1], n[0]])
        base = c * n
        region = np.array([base + big * t, base + big * t + big * n,
                           base - big * t + big * n, base - big * t])
        if oracles.area(region) < 0:
            region = region[::-1]
        clipped = oracles.clip_polygon(P[k], region)
        area = oracles.area(clipped)
        assert got[k, 0] == pytest.approx(area, rel=1e-11, abs=1e-13 * R5 * R5), k
        if area > 1e-9 * R5 * R5:
            contacts += 1
            # chord of P's outline along the wall line
            pts = []
            for v in range(len(P[k])):
                a, b = P[k][v], P[k][(v + 1) % len(P[k])]
                fa, fb = n @ a - c, n @ b - c
                if (fa >= 0) != (fb >= 0):
                    pts.append(a + fa / (fa - fb) * (b - a))
            assert len(pts) == 2, k
            chord = np.linalg.norm(pts[1] - pts[0])
            assert got[k, 3] == pytest.approx(chord, rel=1e-10)
            np.testing.assert_allclose(got[k, 1:3], 0.5 * (pts[0] + pts[1]), atol=1e-15)
            assert got[k, 4] == pytest.approx(area / chord, rel=1e-10)
            if area > 1e-6 * R5 * R5:
                np.testing.assert_allclose(got[k, 5:7], polygon_properties(clipped)[1],
                                           atol=1e-12)
        else:
            assert got[k, 0] <= 1e-9 * R5 * R5
    assert contacts > 300


# -- edge cases ----------------------------------------------------------------------

def pp(P, Q, cq=None):
    """Engine geometry of one pair: (area, normal, point, segment, depth)."""
    P, Q = np.asarray(P, float), np.asarray(Q, float)
    if cq is None:
        cq = polygon_properties(Q)[1]
    r = gh.polygon_polygon(P[None], Q[None], np.asarray(cq, float)[None])[0]
    return r[0], r[1:3], r[3:5], r[5], r[6]


def oracle_area(P, Q):
    return oracles.area(oracles.clip_polygon(np.asarray(P, float), np.asarray(Q, float)))


def test_facing_parallel_edges_depth_is_the_penetration():
    """A face of P parallel to a face of Q, overlapping by delta: u_n = delta exactly."""
    P = rectangle(8e-3, 4e-3)
    for delta in (1e-9, 1e-7, 1e-5, 1e-3):
        for height in (6e-3, 5e-3):  # Q taller than P: no collinear edges
            for dy in (0.0, 0.3e-3):
                cq = np.array([8e-3 - delta, dy])
                Q = rectangle(8e-3, height) + cq
                area, n, o, seg, depth = pp(P, Q, cq)
                assert area == pytest.approx(delta * 4e-3, rel=1e-9)
                assert depth == pytest.approx(delta, rel=1e-9)
                assert seg == pytest.approx(4e-3, rel=1e-12)
                np.testing.assert_allclose(n, [1.0, 0.0], atol=1e-15)
                np.testing.assert_allclose(o, [4e-3 - delta, 0.0], atol=1e-15)


def test_collinear_edges_do_not_double_count():
    """Two equal rectangles side by side at the same height overlapping by delta.

    Their top edges and bottom edges are collinear. The overlap is the rectangle
    delta x 4 mm; the clipping of P's edges by Q and of Q's edges by P both keep the
    shared top and bottom pieces, so each is summed twice in the shoelace sum.
    """
    P = rectangle(8e-3, 4e-3)
    delta = 1e-4
    cq = np.array([8e-3 - delta, 0.0])
    area, n, o, seg, depth = pp(P, P + cq, cq)
    assert oracle_area(P, P + cq) == pytest.approx(delta * 4e-3, rel=1e-9)
    assert area == pytest.approx(delta * 4e-3, rel=1e-9)
    assert depth == pytest.approx(delta, rel=1e-9)


def rotated(v, angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(v) @ np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("turn", [0.0, 0.3, 2.0])
def test_vertex_on_vertex(turn):
    """A diamond (half-diagonal s) with a vertex exactly on the square P's corner (a, a).

    Hanging below the corner, the diamond's left half is inside P: area s^2, contact
    segment along P's side (length 2 s), depth s / 2, normal along +x. Beside or above
    the corner, the two touch at the one point: no contact. The whole configuration is
    turned about the origin to leave the axes."""
    a = 4e-3
    P = rotated(rectangle(2 * a, 2 * a, 4), turn)
    for s in (1e-3, 3e-3):
        diamond = np.array([[0.0, -s], [s, 0.0], [0.0, s], [-s, 0.0]])
        hanging = rotated(diamond + [a, a - s], turn)
        area, n, o, seg, depth = pp(P, hanging)
        assert area == pytest.approx(s * s, rel=1e-12)
        assert seg == pytest.approx(2 * s, rel=1e-12)
        assert depth == pytest.approx(s / 2, rel=1e-12)
        np.testing.assert_allclose(n, rotated([1.0, 0.0], turn), atol=1e-12)
        np.testing.assert_allclose(o, rotated([a, a - s], turn), atol=1e-15)
        assert area == pytest.approx(oracle_area(P, hanging), rel=1e-12)
        for shift in ([a + s, a], [a, a + s]):  # beside, above: vertex to vertex only
            Q = rotated(diamond + shift, turn)
            area, n, o, seg, depth = pp(P, Q)
            assert area <= 1e-12 * s * s
            assert abs(oracle_area(P, Q)) <= 1e-12 * s * s


@pytest.mark.parametrize("turn", [0.0, 0.3, 2.0])
def test_tips_crossing_by_picometres(turn):
    """Two diamonds (half-diagonal 5 mm) tip to tip, overlapping by delta down to 1e-12 m:
    the overlap is a rhombus of diagonals delta (area delta^2 / 2, segment delta, depth
    delta / 2), and the same for a tip pressed delta into the floor (a triangle: area
    delta^2, segment 2 delta). Overlaps this small are what contacts as stiff as the
    grain material (c_n = 1) carry. A shoelace about P's centroid has a rounding error
    of ~ s^2 eps = 1e-21 m2, which made such a contact's depth micrometres."""
    s = R5
    P = rotated(np.array([[0.0, -s], [s, 0.0], [0.0, s], [-s, 0.0]]), turn)
    for delta in (1e-12, 1e-10, 1e-8, 1e-6):
        Q = P + rotated([2 * s - delta, 0.0], turn)
        area, n, o, seg, depth = pp(P, Q)
        assert area == pytest.approx(delta**2 / 2, rel=1e-5)
        assert seg == pytest.approx(delta, rel=1e-5)
        assert depth == pytest.approx(delta / 2, rel=1e-5)
        np.testing.assert_allclose(n, rotated([1.0, 0.0], turn), atol=1e-5)
        wall_n = rotated([0.0, -1.0], turn)  # the floor below P's lowest tip
        area, o, g, seg, depth = gh.polygon_halfplane(P[None], wall_n[None],
                                                      np.array([s - delta]))[0][[0, 1, 5, 3, 4]]
        assert area == pytest.approx(delta**2, rel=1e-5)
        assert seg == pytest.approx(2 * delta, rel=1e-5)
        assert depth == pytest.approx(delta / 2, rel=1e-5)


def test_vertex_exactly_on_an_edge():
    """A vertex of Q touching P's top face: no contact; pushed in by d: a triangle."""
    a = 4e-3
    P = rectangle(2 * a, 2 * a, 6)
    tri = np.array([[0.0, 0.0], [2e-3, 2e-3], [-2e-3, 2e-3]])  # vertex pointing down
    area, n, o, seg, depth = pp(P, tri + [0.5e-3, a])
    assert area <= 0.0 and np.all(np.isfinite([area, *n, *o, seg, depth]))
    for d in (1e-9, 1e-6, 1e-4):
        Q = tri + [0.5e-3, a - d]
        area, n, o, seg, depth = pp(P, Q)
        # the triangle below y = a has half-width d, height d: area d^2, chord 2d
        assert area == pytest.approx(d * d, rel=1e-6)
        assert seg == pytest.approx(2 * d, rel=1e-6)
        assert depth == pytest.approx(d / 2, rel=1e-6)
        np.testing.assert_allclose(n, [0.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(o, [0.5e-3, a], atol=1e-12)
    # a vertex of P in the middle of a face (a padding vertex) under Q's vertex
    pad_mid = np.array([0.0, -a])
    assert np.any(np.all(np.isclose(P, pad_mid, rtol=0, atol=1e-18), axis=1))
    Q = -tri + [0.0, -a + 1e-6]  # vertex pointing up, 1 um into the bottom face
    area, n, o, seg, depth = pp(P, Q)
    assert area == pytest.approx(1e-12, rel=1e-6) and depth == pytest.approx(0.5e-6, rel=1e-6)
    np.testing.assert_allclose(n, [0.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(o, [0.0, -a], atol=1e-12)


def test_deep_overlap_matches_oracle_and_is_finite():
    rng = np.random.default_rng(15)
    P = np.array([random_hexagon(rng) for _ in range(300)])
    Q0 = np.array([random_hexagon(rng) for _ in range(300)])
    C = rng.normal(size=(300, 2)) * 0.5e-3  # centroids almost on top of each other
    got = gh.polygon_polygon(P, Q0 + C[:, None], C)
    for k in range(300):
        ref = oracle_area(P[k], Q0[k] + C[k])
        assert got[k, 0] == pytest.approx(ref, rel=1e-11)
        assert np.all(np.isfinite(got[k]))
        assert abs(np.linalg.norm(got[k, 1:3]) - 1) < 1e-12
        assert got[k, 1:3] @ C[k] >= 0  # from P towards Q
        assert got[k, 6] > 0


def test_one_polygon_inside_the_other():
    big = rectangle(20e-3, 20e-3)
    small = centred(ellipse_hexagon(3e-3, 2e-3, 0.4))[0]
    for cq in ([1e-3, 2e-3], [0.0, 0.0]):
        cq = np.array(cq)
        for P, Q, c in ((big, small + cq, cq), (small, big - cq, -cq)):
            area, n, o, seg, depth = pp(P, Q, c)
            assert np.all(np.isfinite([area, *n, *o, seg, depth]))
            assert area == pytest.approx(polygon_properties(small)[0], rel=1e-12)
            assert seg == 0.0  # the containment fallback
            assert depth == pytest.approx(math.sqrt(area), rel=1e-12)
            assert abs(np.linalg.norm(n) - 1) < 1e-12
            if np.any(c != 0):
                np.testing.assert_allclose(n, c / np.linalg.norm(c), atol=1e-12)


def test_halfplane_edge_cases():
    P = rectangle(8e-3, 4e-3)  # flat face on a wall at y = -2 mm + d
    down = np.array([[0.0, -1.0]])
    for d in (0.0, 1e-9, 1e-6, 1e-3):
        r = gh.polygon_halfplane(P[None], down, np.array([2e-3 - d]))[0]
        if d == 0.0:
            # touching: zero area, no contact (the engine ignores the other outputs)
            assert r[0] <= 0.0
        else:
            assert np.all(np.isfinite(r))
            assert r[0] == pytest.approx(8e-3 * d, rel=1e-9)
            assert r[3] == pytest.approx(8e-3, rel=1e-12)
            assert r[4] == pytest.approx(d, rel=1e-9)  # depth: the penetration exactly
            np.testing.assert_allclose(r[1:3], [0.0, -2e-3 + d], atol=1e-15)
    # a vertex exactly on the wall line (diamond): no contact; pushed in: a triangle
    diamond = np.array([[0.0, -2e-3], [2e-3, 0.0], [0.0, 2e-3], [-2e-3, 0.0]])
    r = gh.polygon_halfplane(diamond[None], down, np.array([2e-3]))[0]
    assert r[0] <= 0.0
    r = gh.polygon_halfplane(diamond[None], down, np.array([2e-3 - 1e-6]))[0]
    assert r[0] == pytest.approx(1e-12, rel=1e-6)
    assert r[4] == pytest.approx(0.5e-6, rel=1e-6)


# -- continuity -----------------------------------------------------------------------

def test_sliding_over_a_corner_is_continuous():
    """Q (a vertex pointing down) slides along P's top face, over the corner and off.

    Depth (the normal-force proxy) and the normal's direction must change by small
    amounts per small increment: no jump when the crossing points change edges (at the
    corner) and no flip of the normal.
    """
    a = 4e-3
    P = rectangle(2 * a, 2 * a)
    r1 = 3e-3
    Q0 = centred(ellipse_hexagon(r1, 2e-3, -np.pi / 2))[0]  # lowest vertex at (0, -r1)
    delta = 0.1e-3  # initial penetration of the vertex into P's top face
    h = 1e-6  # m per increment
    xs = np.arange(0.0, a + 3e-3, h)
    C = np.stack([xs, np.full_like(xs, a + r1 - delta)], axis=1)
    got = gh.polygon_polygon(np.repeat(P[None], len(xs), 0), Q0[None] + C[:, None], C)
    on = got[:, 0] > 0
    assert on[0] and not on[-1]
    last = np.flatnonzero(on)[-1]
    depth, normal = got[: last + 1, 6], got[: last + 1, 1:3]
    assert np.all(np.isfinite(got))
    # depth: starts as the vertex's mean penetration, ends at 0, moves by O(h) a step
    assert depth[0] == pytest.approx(delta / 2, rel=1e-3)
    assert depth[-1] < 1e-2 * delta
    assert np.abs(np.diff(depth)).max() < 5 * h
    # normal: unit, never flips, turns by a bounded angle per increment
    dots = np.einsum("ki,ki->k", normal[1:], normal[:-1])
    assert dots.min() > math.cos(0.05)
    assert np.all(np.einsum("ki,ki->k", normal, C[: last + 1]) > 0)
    # it turns from vertical (on the face) towards horizontal (past the corner)
    assert normal[0] == pytest.approx([0.0, 1.0], abs=1e-12)
    assert abs(normal[-1][0]) > 0.5


def test_tilting_on_the_floor_is_continuous():
    """A hexagon's face on the floor, tilted in small steps until only a vertex is in.

    The centroid stays at a fixed height (penetration ``pen`` when flat). While both ends
    of the face are in, the mean depth stays ``pen`` to first order; once one end leaves
    (|theta| > 2 pen / L) the overlap is a triangle whose depth is half that of the
    deeper corner, ``(pen + L/2 sin theta) / 2``, equal to ``pen`` at the switch. Depth
    and the force point (chord middle) move by O(L dtheta) per step: no jump when a
    crossing point moves from the face to the next edge.
    """
    r1, r2 = 5e-3, 3e-3
    hexagon = centred(ellipse_hexagon(r1, r2, 0.0))[0]  # bottom face of length r1
    pen = 2e-6
    y_c = r2 * math.sqrt(3) / 2 - pen  # centroid height above the floor
    dtheta = 1e-7
    angles = np.arange(-6 * pen / r1, 6 * pen / r1, dtheta)
    c, s = np.cos(angles), np.sin(angles)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    P = np.einsum("kij,vj->kvi", rot, hexagon)
    got = gh.polygon_halfplane(P, np.tile([0.0, -1.0], (len(angles), 1)),
                               np.full(len(angles), y_c))
    assert np.all(got[:, 0] > 0) and np.all(np.isfinite(got))
    depth, point = got[:, 4], got[:, 1:3]
    flat = np.argmin(np.abs(angles))
    assert depth[flat] == pytest.approx(pen, rel=1e-3)  # the chord is a little longer
    # one end of the face out: a triangle whose depth is half the deepest corner's
    corner = pen + 0.5 * r1 * np.abs(np.sin(angles[0]))
    assert depth[0] == pytest.approx(corner / 2, rel=1e-3)
    assert np.abs(np.diff(depth)).max() < 0.5 * r1 * dtheta
    assert np.linalg.norm(np.diff(point, axis=0), axis=1).max() < 1e-3 * r1


# -- shapes -----------------------------------------------------------------------------

def test_polygon_properties_of_a_rectangle():
    a, b = 7e-3, 3e-3
    for offset in ((0.0, 0.0), (1e-2, -2e-3)):
        v = rectangle(a, b, 4) + np.array(offset)
        area, c, polar = polygon_properties(v)
        assert area == pytest.approx(a * b, rel=1e-14)
        np.testing.assert_allclose(c, offset, atol=1e-17)
        assert polar == pytest.approx((a * a + b * b) * a * b / 12.0, rel=1e-12)


def test_polygon_properties_of_hexagons_and_triangles():
    R = 5e-3
    area, c, polar = polygon_properties(ellipse_hexagon(R, R, 0.3))
    assert area == pytest.approx(1.5 * math.sqrt(3) * R * R, rel=1e-14)
    np.testing.assert_allclose(c, 0.0, atol=1e-18)
    assert polar == pytest.approx(5 * math.sqrt(3) / 8 * R**4, rel=1e-13)
    # the paper's grain: an affine image (r1, r2) of the regular hexagon, any rotation
    r1, r2 = 5e-3, 2e-3
    for theta in (0.0, 0.7, 2.0):
        area, c, polar = polygon_properties(ellipse_hexagon(r1, r2, theta))
        assert area == pytest.approx(1.5 * math.sqrt(3) * r1 * r2, rel=1e-14)
        assert polar == pytest.approx(5 * math.sqrt(3) / 16 * r1 * r2 * (r1**2 + r2**2),
                                      rel=1e-13)
    # right triangle with legs a, b
    a, b = 6e-3, 2e-3
    area, c, polar = polygon_properties(np.array([[0, 0], [a, 0], [0, b]]))
    assert area == pytest.approx(a * b / 2, rel=1e-14)
    np.testing.assert_allclose(c, [a / 3, b / 3], rtol=1e-14)
    assert polar == pytest.approx(a * b * (a * a + b * b) / 36, rel=1e-12)
    with pytest.raises(ValueError):
        polygon_properties(np.array([[0, 0], [0, b], [a, 0]]))  # clockwise


def test_pad_vertices_keeps_outline_and_mass_properties():
    tri = np.array([[0, 0], [6e-3, 0], [1e-3, 4e-3]])
    for n in (3, 4, 6, 9):
        padded = pad_vertices(tri, n)
        assert padded.shape == (n, 2)
        for ref, got in zip(polygon_properties(tri), polygon_properties(padded)):
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-20)
        # every original vertex kept in order, every inserted one on an original edge
        keep = [int(np.flatnonzero(np.all(padded == v, axis=1))[0]) for v in tri]
        assert keep == sorted(keep)
        for p in padded:
            on_edge = any(abs(oracles.cross(tri[(k + 1) % 3] - tri[k], p - tri[k])) < 1e-18
                          for k in range(3))
            assert on_edge
    with pytest.raises(ValueError):
        pad_vertices(np.zeros((7, 2)), 6)
    # a padded rectangle collides like the plain one
    P4, P6 = rectangle(8e-3, 4e-3, 4), rectangle(8e-3, 4e-3, 6)
    Q = centred(ellipse_hexagon(5e-3, 2e-3, 1.0))[0] + [6e-3, 3e-3]
    cq = np.array([6e-3, 3e-3])
    r4 = gh.polygon_polygon(P4[None], Q[None], cq[None])[0]
    r6 = gh.polygon_polygon(P6[None], Q[None], cq[None])[0]
    np.testing.assert_allclose(r6, r4, rtol=1e-12, atol=1e-18)


def test_crossing_tips_normal_is_symmetric_and_continuous():
    """A hexagon's tip and its mirror image's tip pass each other (mirror line x = 0).

    The overlap is mirror-symmetric, so its contact normal must be along x. Both tip
    edges lie below the tip here, so the outlines cross four times: twice on the mirror
    line and once near each tip; the engine's 'two farthest' rule then joins the bottom
    point to one of the two off-axis points, whichever round-off favours.
    """
    shape = centred(ellipse_hexagon(5e-3, 2.5e-3, 0.4))[0]
    c, s = math.cos(0.328456), math.sin(0.328456)
    P0 = shape @ np.array([[c, s], [-s, c]])  # rotated by 0.328 rad: tip at the top right
    tip = P0[np.argmax(P0[:, 0])]
    normals = []
    for delta in np.linspace(1e-9, 1e-7, 40):
        cp = np.array([delta - tip[0], -tip[1]])  # P's tip at (delta, 0)
        P = P0 + cp
        Q = mirror_polygon(P)
        cq = polygon_properties(Q)[1]
        area, n, o, seg, depth = pp(P - cp, Q - cp, cq - cp)
        assert area > 0
        assert len(oracles.crossing_points(P, Q)) == 4
        normals.append(n)
    normals = np.array(normals)
    np.testing.assert_allclose(np.abs(normals[:, 0]), 1.0, atol=1e-9)
    assert np.abs(normals[:, 1]).max() < 1e-6


def mirror_polygon(v):
    """x -> -x, vertex order reversed to stay CCW."""
    return (v * np.array([-1.0, 1.0]))[::-1].copy()
