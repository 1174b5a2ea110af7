"""Contact geometry of convex polygons: overlap area, crossing points, contact frame.

Pure ``ti.func`` s, no state. The method (one reading of the paper's "contact segment
relating the couple of intersection points", docs/paper.md):

* Each edge of P is clipped against the half-planes of Q's edges (Cyrus-Beck): the piece
  of the edge inside Q is ``[t0, t1]`` in the edge's parameter. The pieces of P inside Q
  and of Q inside P are exactly the boundary of the overlap polygon, so the shoelace sum
  of their cross products is the overlap area, with no intermediate polygon buffer.
* Along P's outline, consecutive pieces that meet at a shared vertex form one *chain*
  (an arc of P inside Q). A chain starts at an entry point and ends at an exit point:
  these are the crossing points of the two outlines. Continuity through a vertex is
  judged from both adjacent pieces, so vertex-on-edge and vertex-on-vertex cases stay
  consistent.
* With two crossing points (one chain: the generic case for convex grains), the contact
  segment joins them; ``t`` is along it, ``n`` perpendicular to it, oriented from P's
  centroid towards Q's, and the reference point ``o`` is its middle. With more (two
  corners crossing each other) the chords of the chains are added and ``o`` is the mean
  of the crossing points. With no
  crossing point (one polygon inside the other) the frame falls back to the line of
  centroids and the overlap centroid, and ``segment`` is returned as 0.
* The overlap ``u_n`` is the overlap area divided by the segment length: the mean
  penetration depth. It goes to 0 continuously as a contact opens, also at a corner.

Speed: the edge loops are runtime loops, not unrolled, and the engine calls each function
from one site only (the sleeper is a padded polygon): the inlined, fully unrolled overlap
is large, and the step ran faster with less code in its loop (``docs/performance.md``).
Before clipping, the side values of each polygon's vertices on the other's edge lines
screen out the edges that are wholly outside (and pairs that an edge line separates);
the screen only skips clips whose result is empty, so it changes no result to the bit
(``tests/test_geometry.py``).

All coordinates passed in are relative to P's centroid (precision: positions are ~0.1 m,
overlaps ~1e-6 m). Vertices are CCW; a polygon's vertex count is static (shapes with
fewer vertices are padded with collinear vertices, :func:`tigrain.physics.shapes`).
"""


import taichi as ti

vec2 = ti.math.vec2


@ti.func
def cross2(a, b):
    """z-component of the cross product of two 2-vectors."""
    return a[0] * b[1] - a[1] * b[0]


@ti.func
def perp(a):
    """``a`` rotated by +90 degrees."""
    return vec2(-a[1], a[0])


@ti.func
def fmax(a, b):
    """The larger of two floats, ``a`` on a tie: one ``maxsd``. Taichi's fast math leaves
    out LLVM's no-NaN flag, so ``ti.max`` is a ``maxnum`` with its NaN handling (a compare
    and a blend more, on the hot path of every contact). A NaN here has come from a NaN in
    the state, which the blow-up check catches (``Engine.check_grain``)."""
    return ti.select(b > a, b, a)


@ti.func
def fmin(a, b):
    """The smaller of two floats, ``a`` on a tie (see :func:`fmax`)."""
    return ti.select(b < a, b, a)


@ti.func
def clip_segment_polygon(a, b, Q: ti.template(), strict: ti.template(), S: ti.template(),
                         row):
    """Parameter interval ``[t0, t1]`` of segment a->b inside convex CCW polygon Q.

    ``S[row, m]`` is a's side value on Q's edge line m (> 0 inside), which the overlap's
    screen has already computed (:func:`_side_values`). Returns ``(t0, t1)``; the piece is
    empty unless ``t1 > t0``. A segment lying on one of Q's edge lines counts as inside
    unless ``strict``: the second pass of an overlap uses ``strict`` so that collinear
    pieces of the two outlines are summed once.
    """
    d = b - a
    t0 = 0.0
    t1 = 1.0
    nq = ti.static(Q.n)
    for m in ti.static(range(nq)):
        e = vec2(Q[(m + 1) % nq, 0] - Q[m, 0], Q[(m + 1) % nq, 1] - Q[m, 1])
        f0 = S[row, m]  # cross2(e, a - q_m): >= 0 inside the half-plane of edge m
        df = cross2(e, d)
        if df > 0.0:
            t0 = fmax(t0, -f0 / df)
        elif df < 0.0:
            t1 = fmin(t1, -f0 / df)
        elif f0 < 0.0 or (ti.static(strict) and f0 <= 0.0):
            t1 = -1.0  # parallel and outside (or on the line, strict): empty
    return t0, t1


@ti.func
def separated_along(P: ti.template(), Q: ti.template(), axis):
    """True when the projections of P and Q on ``axis`` do not overlap (a cheap
    separating-axis test: the line of centroids separates most non-touching neighbours)."""
    p_max = -1e30
    q_min = 1e30
    for k in ti.static(range(P.n)):
        p_max = fmax(p_max, P[k, 0] * axis[0] + P[k, 1] * axis[1])
    for k in ti.static(range(Q.n)):
        q_min = fmin(q_min, Q[k, 0] * axis[0] + Q[k, 1] * axis[1])
    return p_max < q_min


@ti.func
def edge_separation(P: ti.template(), Q: ti.template()):
    """The largest gap between Q and P along the outward normals of P's edges, m: the
    distance of Q's nearest vertex beyond an edge line of P, maximised over P's edges
    (negative when no edge line of P has all of Q beyond it). With the same of Q's
    edges, a lower bound on the distance of two convex polygons (separating axes).
    Runtime loops: it runs at neighbour builds only. Zero-length edges (padding) count
    for nothing."""
    npv = ti.static(P.n)
    best = -1e30
    for m in range(npv):
        p0 = vec2(P[m, 0], P[m, 1])
        e = vec2(P[(m + 1) % npv, 0], P[(m + 1) % npv, 1]) - p0
        length = e.norm()
        if length > 0.0:
            inside = -1e30  # the largest side value of Q's vertices (> 0: inside)
            for k in range(Q.n):
                inside = fmax(inside, cross2(e, vec2(Q[k, 0], Q[k, 1]) - p0))
            best = fmax(best, -inside / length)
    return best


@ti.func
def clip_segment_halfplane(a, b, wall_n, wall_c):
    """Interval of segment a->b inside the wall region ``dot(wall_n, p) >= wall_c``."""
    d = b - a
    f0 = wall_n.dot(a) - wall_c
    df = wall_n.dot(d)
    t0 = 0.0
    t1 = 1.0
    if df > 0.0:
        t0 = fmax(t0, -f0 / df)
    elif df < 0.0:
        t1 = fmin(t1, -f0 / df)
    elif f0 < 0.0:
        t1 = -1.0
    return t0, t1


@ti.func
def _crossings(P: ti.template(), T0: ti.template(), T1: ti.template()):
    """Crossing points along P's pieces: returns (n_points, chord, middle, entry, exit).

    A piece that does not continue a live piece through their shared vertex starts at an
    entry point; one that is not continued ends at an exit point. ``chord`` is the sum
    over chains of (exit - entry): the contact segment for one chain (the generic case
    for convex grains); with several chains (two corners crossing) their chords add up,
    which keeps the frame symmetric and continuous. ``middle`` is the mean of the
    crossing points; ``entry`` and ``exit`` are the last ones met. ``n_points`` is 0
    when P's outline never crosses Q's.
    """
    npv = ti.static(P.n)
    n_pts = 0
    chord = vec2(0.0)
    total = vec2(0.0)
    entry = vec2(0.0)
    exit_ = vec2(0.0)
    for k in range(npv):
        kp = (k + npv - 1) % npv
        kn = (k + 1) % npv
        if T1[k] > T0[k]:
            a = vec2(P[k, 0], P[k, 1])
            b = vec2(P[kn, 0], P[kn, 1])
            # continuity through vertex k (with the previous edge) and vertex k+1 (next)
            cont_in = T1[kp] > T0[kp] and T1[kp] >= 1.0 and T0[k] <= 0.0
            cont_out = T1[kn] > T0[kn] and T1[k] >= 1.0 and T0[kn] <= 0.0
            if not cont_in:
                entry = a + T0[k] * (b - a)
                chord -= entry
                total += entry
                n_pts += 1
            if not cont_out:
                exit_ = a + T1[k] * (b - a)
                chord += exit_
                total += exit_
                n_pts += 1
    middle = vec2(0.0)
    if n_pts > 0:
        middle = total / n_pts
    return n_pts, chord, middle, entry, exit_


@ti.func
def _side_values(P: ti.template(), Q: ti.template()):
    """``S[k, m] = cross2(q_{m+1} - q_m, p_k - q_m)``: the side value of P's vertex k on
    Q's edge line m (> 0 inside), as a (P.n, Q.n) matrix. They are the clipping's ``f0``
    of each of P's edges against Q (:func:`clip_segment_polygon`) and the screen's
    (:func:`_edges_outside`): computed once for both."""
    npv = ti.static(P.n)
    nqv = ti.static(Q.n)
    S = ti.Matrix.zero(float, npv, nqv)
    for m in ti.static(range(nqv)):
        q0 = vec2(Q[m, 0], Q[m, 1])
        e = vec2(Q[(m + 1) % nqv, 0], Q[(m + 1) % nqv, 1]) - q0
        for k in ti.static(range(npv)):
            S[k, m] = cross2(e, vec2(P[k, 0], P[k, 1]) - q0)
    return S


@ti.func
def _edges_outside(S: ti.template(), tol):
    """Which edges of P lie wholly outside Q, judged on Q's edge lines, and whether one
    of those lines separates all of P from Q, from the side values ``S`` of P's vertices
    on Q's edge lines (:func:`_side_values`).

    An edge of P whose two ends are both beyond one edge line by more than ``tol`` (a
    margin far above the rounding of the products) is clipped away entirely, whatever the
    rounding: skipping its clip changes no result. Returns ``(outside, separated)``: a
    bit mask over P's edges (bit k set: skip edge k) and a bool. (Bit masks, not i32
    vectors: LLVM 15's x86 back end fails on the vector form when Q has three vertices
    and P more.)
    """
    npv = ti.static(S.n)
    nqv = ti.static(S.m)
    ti.static_assert(npv <= 30, "the screen's bit masks hold up to 30 vertices")
    full = ti.static((1 << npv) - 1)
    outside = 0
    separated = False
    for m in ti.static(range(nqv)):
        beyond = 0  # bit k: vertex k beyond line m
        for k in ti.static(range(npv)):
            beyond |= ti.select(S[k, m] < -tol, 1 << k, 0)
        # edge k runs from vertex k to vertex k + 1: both ends beyond the line
        outside |= beyond & ((beyond >> 1) | ((beyond & 1) << (npv - 1)))
        separated = separated or beyond == full
    return outside, separated


@ti.func
def _shoelace(pa, pb, o, found, area2, csum):
    """Add the outline piece pa->pb to the shoelace sums of an overlap polygon.

    The sums are taken about ``o``, the start of the first piece (set here when ``found``
    is False): the rounding error of a cross product is then relative to the overlap's
    own size, not to the grain's. About the grain's centroid it is ~ r^2 eps (1e-21 m2
    for 5 mm grains), which divided by a contact segment of nanometres (stiff contacts,
    vertex on vertex) gave overlaps of micrometres and forces of 1e5 N.
    Returns the updated ``(o, found, area2, csum)``.
    """
    origin = o
    if not found:
        origin = pa
    a = pa - origin
    b = pb - origin
    c = cross2(a, b)
    return origin, True, area2 + c, csum + (a + b) * c


@ti.func
def overlap_polygon_polygon(P: ti.template(), Q: ti.template(), cq, reach2,
                            screen: ti.template() = True):
    """Overlap of convex polygons P and Q (both CCW, coordinates relative to P's centroid).

    ``cq`` is Q's centroid (relative); ``reach2`` the sum of the two polygons' squared
    circumradii about their centroids (the scale of the screen's margin). Returns
    ``(area, normal, point, centroid, segment, depth)``: overlap area (m2); unit normal
    from P towards Q; reference point ``o``, the middle of the contact segment
    (relative); the overlap polygon's centroid (relative); length of the contact segment
    (m, 0 for the containment fallback); mean penetration depth ``u_n = area / segment``
    (m). ``area <= 0`` means no contact.
    """
    npv = ti.static(P.n)
    nqv = ti.static(Q.n)
    T0 = ti.Vector.zero(float, npv)
    T1 = ti.Vector.zero(float, npv)
    # shoelace sums about the start ``o`` of the first piece found (see _shoelace)
    area2 = 0.0  # twice the area
    csum = vec2(0.0)  # sum of (a + b) cross(a, b) about o: 6 area x (centroid - o)
    o = vec2(0.0)
    found = False
    # An edge wholly beyond one of the other polygon's edge lines has no piece inside
    # it; its clip is skipped (the margin: 1e-9 of the polygons' squared circumradii,
    # about their centroids). A line that has all of the other polygon beyond it
    # separates the two: no overlap, nothing clipped.
    tol = 1e-9 * reach2
    skip_p = 0  # bit masks of the edges whose clips are skipped
    skip_q = 0
    sep_p = False
    sep_q = False
    S_pq = _side_values(P, Q)  # P's vertices on Q's edge lines
    S_qp = _side_values(Q, P)
    if ti.static(screen):  # off: every edge clipped (tests: the screen changes nothing)
        skip_p, sep_p = _edges_outside(S_pq, tol)
        skip_q, sep_q = _edges_outside(S_qp, tol)
    if not (sep_p or sep_q):
        for k in range(npv):
            a = vec2(P[k, 0], P[k, 1])
            b = vec2(P[(k + 1) % npv, 0], P[(k + 1) % npv, 1])
            T1[k] = -1.0
            if (skip_p >> k) & 1 == 0:
                t0, t1 = clip_segment_polygon(a, b, Q, False, S_pq, k)
                T0[k] = t0
                T1[k] = t1
                if t1 > t0:
                    o, found, area2, csum = _shoelace(a + t0 * (b - a), a + t1 * (b - a),
                                                      o, found, area2, csum)
        for m in range(nqv):
            a = vec2(Q[m, 0], Q[m, 1])
            b = vec2(Q[(m + 1) % nqv, 0], Q[(m + 1) % nqv, 1])
            if (skip_q >> m) & 1 == 0:
                t0, t1 = clip_segment_polygon(a, b, P, True, S_qp, m)
                if t1 > t0:
                    o, found, area2, csum = _shoelace(a + t0 * (b - a), a + t1 * (b - a),
                                                      o, found, area2, csum)
    area = 0.5 * area2
    normal = vec2(0.0)
    point = vec2(0.0)
    centroid = vec2(0.0)
    segment = 0.0
    depth = 0.0
    if area > 0.0:
        centroid = o + csum / (3.0 * area2)
        n_pts, s, mid, entry, exit_ = _crossings(P, T0, T1)
        segment = s.norm()
        if n_pts >= 2 and segment > 0.0:
            normal = perp(s) / segment
            point = mid
            depth = area / segment
        else:
            # containment: line of centroids, overlap centroid, depth from the area
            point = centroid
            d = cq
            dn = d.norm()
            normal = vec2(0.0, 1.0)
            if dn > 0.0:
                normal = d / dn
            segment = 0.0
            depth = ti.sqrt(area)
        if normal.dot(cq) < 0.0:
            normal = -normal
    return area, normal, point, centroid, segment, depth


@ti.func
def overlap_polygon_halfplane(P: ti.template(), wall_n, wall_c):
    """Overlap of convex polygon P with the wall region ``dot(wall_n, p) >= wall_c``.

    ``wall_n`` is the unit normal pointing into the wall (from the grain towards it).
    Returns ``(area, point, centroid, segment, depth)``; the contact normal is ``wall_n``.
    """
    npv = ti.static(P.n)
    T0 = ti.Vector.zero(float, npv)
    T1 = ti.Vector.zero(float, npv)
    area2 = 0.0
    csum = vec2(0.0)
    o = vec2(0.0)
    found = False
    for k in range(npv):
        a = vec2(P[k, 0], P[k, 1])
        b = vec2(P[(k + 1) % npv, 0], P[(k + 1) % npv, 1])
        t0, t1 = clip_segment_halfplane(a, b, wall_n, wall_c)
        T0[k] = t0
        T1[k] = t1
        if t1 > t0:
            o, found, area2, csum = _shoelace(a + t0 * (b - a), a + t1 * (b - a), o, found,
                                              area2, csum)
    area = 0.0
    point = vec2(0.0)
    centroid = vec2(0.0)
    segment = 0.0
    depth = 0.0
    if found:
        n_pts, chord, mid, entry, exit_ = _crossings(P, T0, T1)
        if n_pts == 2:
            # the chord along the wall closes the outline
            o, found, area2, csum = _shoelace(exit_, entry, o, found, area2, csum)
            area = 0.5 * area2
            centroid = o + csum / (3.0 * area2)
            segment = (exit_ - entry).norm()
            point = 0.5 * (entry + exit_)
            if segment > 0.0:
                depth = area / segment
        else:
            # the whole grain is inside the wall: flag it with a huge depth
            area = 0.5 * area2
            centroid = o + csum / (3.0 * area2)
            point = centroid
            depth = 1.0e30
    return area, point, centroid, segment, depth
