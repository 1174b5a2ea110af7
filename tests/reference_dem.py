"""A second implementation of the model in plain numpy: the reference the engine's whole
step is checked against (``tests/test_reference_dem.py``).

Written from the model's statement (``docs/model.md``, the docstrings of
``tigrain/physics/contact_law.py`` and ``tigrain/physics/integrators.py``), not from the engine's kernels,
and as simply as possible: every pair and every boundary is tested every step (no cell
grid, no neighbour list, no screens), the overlap polygon comes from Sutherland-Hodgman
clipping (``tests/oracles.py``) and the crossing points from intersecting every edge
with every edge, contact history is a dict keyed by the pair. What it shares with
the engine is the model:

* grains are rigid convex polygons (body-frame vertices about the centroid), state
  ``q = (x, y, angle)``; the sleeper is a rectangle moving vertically, loaded by ``F0``
  (or ``F0 + dF sin(w t)``) and gravity; floor ``y = 0``, side wall ``x = W``,
  symmetry plane ``x = 0`` with ``mu = 0`` (and without the tangential dashpot unless
  ``symmetry_dashpot``);
* a contact's normal is perpendicular to the segment joining the two crossing points,
  from the owner (the lower grain id; the grain against a boundary) towards the other
  body; ``u_n`` = overlap area / segment length; the force acts at the overlap
  polygon's centroid (``contact.force_point = "centroid"``) or the segment's middle;
* the law of ``eqa4``: ``F_n = max(0, k_n u_n - gamma_n v_n)``, the tangential spring
  ``u_t`` integrated from the contact's first step, Coulomb sliding (``paper``: the
  dashpot on top of ``mu F_n``; ``capped``: ``mu F_n`` alone), ``gamma = alpha sqrt(m
  k)`` on the reduced mass (the grain's own against a boundary); the normal dashpot
  spread over the segment resists the relative spin with ``gamma_n L^2 / 12``;
* velocity Verlet (forces see ``v + dt a``, the second kick corrects) or Gear's
  predictor-corrector with 4-6 values (Allen and Tildesley's coefficients).

The contact segment of an overlap with several arcs (two corners crossing: four
crossing points) is the sum of their chords, its middle the mean of the crossing points,
as the engine reads it; containment (no crossing point) raises, so a test that meets it
says so instead of comparing a reading of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from oracles import clip_by_sides, clip_polygon, cross, oriented_crossings

FLOOR, WALL, SYMMETRY, SLEEPER = range(4)

GEAR = {
    4: (1 / 6, 5 / 6, 1.0, 1 / 3, 0.0, 0.0),
    5: (19 / 120, 3 / 4, 1.0, 1 / 2, 1 / 12, 0.0),
    6: (3 / 20, 251 / 360, 1.0, 11 / 18, 1 / 6, 1 / 60),
}


def perp(a):
    return np.array([-a[1], a[0]])


def polygon_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and centroid of a CCW polygon (shoelace about its first vertex)."""
    p = poly - poly[0]
    c = cross(p, np.roll(p, -1, axis=0))
    a2 = c.sum()
    g = ((p + np.roll(p, -1, axis=0)) * c[:, None]).sum(axis=0) / (3.0 * a2)
    return 0.5 * a2, poly[0] + g


def clip_halfplane(P: np.ndarray, n: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of polygon P inside the region ``n . p >= c`` (one Sutherland-Hodgman
    pass), and the points where P's edges cross the line ``n . p = c``."""
    inside, crossings = clip_by_sides(P, [n @ p - c for p in P])
    return np.array(inside).reshape(-1, 2), np.array(crossings).reshape(-1, 2)


@dataclass
class Contact:
    """What a contact carries between steps, and what it gave this step."""
    age: float = 0.0
    u_t: float = 0.0
    f_n: float = 0.0
    f_t: float = 0.0
    depth: float = 0.0


@dataclass
class ReferenceDEM:
    """Grains (body vertices ``(N, V, 2)``, masses, inertias) in the container, optionally
    under the sleeper; parameters as the scene states them."""
    body: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    width: float
    k_n: float
    k_t: float
    alpha_n: float
    alpha_t: float
    mu: float
    mu_wall: float
    dt: float
    g: float = 9.81
    sliding: str = "paper"
    force_point: str = "centroid"
    integrator: str = "verlet"
    gear_values: int = 5
    symmetry_dashpot: bool = True  # False: no tangential force on the symmetry plane
    # x0, x1, height, mass, F0, dF, omega, cyclic, form ("sine" when absent)
    sleeper: dict | None = None
    time: float = 0.0
    contacts: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.mass)
        self.q = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.a = np.zeros((n, 3))
        self.a[:, 1] = -self.g
        self.d = np.zeros((3, n, 3))  # Gear's third to fifth derivatives
        self.radius = np.linalg.norm(self.body, axis=2).max(axis=1)
        # the sleeper: vertical position of its bottom, its derivatives up to the fifth
        self.s = np.zeros(6)
        self.s[2] = -self.g

    # -- geometry ---------------------------------------------------------------------
    def vertices(self, i: int) -> np.ndarray:
        c, s = math.cos(self.q[i, 2]), math.sin(self.q[i, 2])
        R = np.array([[c, -s], [s, c]])
        return self.body[i] @ R.T + self.q[i, :2]

    def sleeper_rect(self) -> np.ndarray:
        sp = self.sleeper
        y0 = self.s[0]
        y1 = y0 + sp["height"]
        return np.array([[sp["x0"], y0], [sp["x1"], y0], [sp["x1"], y1], [sp["x0"], y1]])

    def frame_polygons(self, P, Q, cq):
        """(area, normal from P to Q, middle, centroid, segment) of two convex polygons."""
        inter = clip_polygon(P, Q)
        if len(inter) < 3:
            return None
        area, centroid = polygon_centroid(inter)
        if area <= 0.0:
            return None
        # the contact segment: the sum of (exit - entry) over the overlap's arcs, i.e. the
        # segment joining the two points of the generic contact, the two chords summed
        # where two corners cross each other
        pts, signs = oriented_crossings(P, Q)
        if len(pts) < 2:
            raise NotImplementedError("no crossing point (one polygon inside the other)")
        chord = (signs[:, None] * pts).sum(axis=0)  # exits - entries
        L = float(np.linalg.norm(chord))
        n = perp(chord) / L
        if n @ cq < 0:
            n = -n
        return area, n, pts.mean(axis=0), centroid, L

    def frame_halfplane(self, P, n, c):
        inter, pts = clip_halfplane(P, n, c)
        if len(inter) < 3:
            return None
        area, centroid = polygon_centroid(inter)
        if area <= 0.0:
            return None
        if len(pts) != 2:
            raise NotImplementedError(f"{len(pts)} crossing points with a wall")
        L = float(np.linalg.norm(pts[1] - pts[0]))
        return area, n, 0.5 * (pts[0] + pts[1]), centroid, L

    def detect(self):
        """Every contact of this configuration: (i, j, area, normal, point, segment)."""
        N = len(self.mass)
        found = []
        verts = [self.vertices(i) for i in range(N)]
        for i in range(N):
            ci, ri = self.q[i, :2], self.radius[i]
            for j in range(i + 1, N):
                cj = self.q[j, :2]
                if np.sum((cj - ci) ** 2) >= (ri + self.radius[j]) ** 2:
                    continue
                f = self.frame_polygons(verts[i], verts[j], cj - ci)
                if f is not None:
                    found.append((i, j, *f))
            # (a boundary out of a grain's reach is skipped: a saving that cannot miss)
            walls = [(FLOOR, np.array([0.0, -1.0]), 0.0, ci[1] - ri < 0.0),  # y <= 0
                     (WALL, np.array([1.0, 0.0]), self.width, ci[0] + ri > self.width),
                     (SYMMETRY, np.array([-1.0, 0.0]), 0.0, ci[0] - ri < 0.0)]  # x <= 0
            for b, n, c, reach in walls:
                f = self.frame_halfplane(verts[i], n, c) if reach else None
                if f is not None:
                    found.append((i, N + b, *f))
            if self.sleeper is not None and ci[1] + ri > self.s[0]:
                R = self.sleeper_rect()
                f = self.frame_polygons(verts[i], R, R.mean(axis=0) - ci)
                if f is not None:
                    found.append((i, N + SLEEPER, *f))
        return found

    # -- forces -----------------------------------------------------------------------
    def velocity_at(self, j: int, p: np.ndarray) -> np.ndarray:
        N = len(self.mass)
        if j < N:
            return self.v[j, :2] + self.v[j, 2] * perp(p - self.q[j, :2])
        if j == N + SLEEPER:
            return np.array([0.0, self.s[1]])
        return np.zeros(2)

    def forces(self):
        """Forces and torques on the grains (N, 3), vertical force on the sleeper; the new
        contact history."""
        N = len(self.mass)
        F = np.zeros((N, 3))
        f_sleeper = 0.0
        new = {}
        for i, j, area, n, middle, centroid, seg in self.detect():
            depth = area / seg
            if not depth > 0.0:
                continue
            p = centroid if self.force_point == "centroid" else middle
            grain = j < N
            m_red = self.mass[i] * self.mass[j] / (self.mass[i] + self.mass[j]) if grain \
                else self.mass[i]
            mu = self.mu if grain else (0.0 if j == N + SYMMETRY else self.mu_wall)
            gam_n = self.alpha_n * math.sqrt(m_red * self.k_n)
            gam_t = self.alpha_t * math.sqrt(m_red * self.k_t)
            if j == N + SYMMETRY and not self.symmetry_dashpot:
                gam_t = 0.0
            t = perp(n)
            v_rel = self.velocity_at(j, p) - self.velocity_at(i, p)
            v_n, v_t = v_rel @ n, v_rel @ t
            f_n = max(0.0, self.k_n * depth - gam_n * v_n)
            old = self.contacts.get((i, j))
            age = 0.0 if old is None else old.age + self.dt
            u = (0.0 if old is None else old.u_t) + v_t * self.dt  # the trial spring
            f_e = -self.k_t * u
            f_t = f_e - gam_t * v_t
            limit = mu * f_n
            if abs(f_t) > limit:
                if self.sliding == "paper":
                    sign = 1.0 if f_e >= 0.0 else -1.0
                    f_t = sign * limit - gam_t * v_t
                    u = -sign * limit / self.k_t
                else:
                    f_t = math.copysign(limit, f_t)
                    u = -f_t / self.k_t
            new[(i, j)] = Contact(age, u, f_n, f_t, depth)
            w_rel = (self.v[j, 2] if grain else 0.0) - self.v[i, 2]
            m_rock = gam_n * seg * seg / 12.0 * w_rel if f_n > 0.0 else 0.0
            force = f_n * n + f_t * t  # on j
            F[i, :2] -= force
            F[i, 2] -= cross(p - self.q[i, :2], force) - m_rock
            if grain:
                F[j, :2] += force
                F[j, 2] += cross(p - self.q[j, :2], force) - m_rock
            elif j == N + SLEEPER:
                f_sleeper += force[1]
        return F, f_sleeper, new

    def load(self, t: float) -> float:
        """The downward load on the sleeper, N: ``F0`` (static), or the cyclic load of the
        scene's ``load.form`` as docs/model.md writes it."""
        sp = self.sleeper
        if not sp["cyclic"]:
            return sp["F0"]
        wt = sp["omega"] * t
        form = sp.get("form", "sine")
        if form == "haversine":
            return sp["F0"] + sp["dF"] * (1.0 - math.cos(wt)) / 2.0
        sine = sp["F0"] + sp["dF"] * math.sin(wt)
        return max(sine, 0.0) if form == "clipped" else sine

    # -- time stepping ----------------------------------------------------------------
    def step(self):
        dt = self.dt
        if self.integrator == "verlet":
            v_half = self.v + 0.5 * dt * self.a
            self.q = self.q + dt * v_half
            self.v = v_half + 0.5 * dt * self.a
            s_half = self.s[1] + 0.5 * dt * self.s[2]
            self.s[0] += dt * s_half
            self.s[1] = s_half + 0.5 * dt * self.s[2]
        else:
            self.q, self.v, self.a, self.d = self._gear_predict(self.q, self.v, self.a,
                                                                self.d)
            sq, sv, sa, sd = self._gear_predict(self.s[0], self.s[1], self.s[2], self.s[3:])
            self.s = np.array([sq, sv, sa, *sd])
        F, f_sleeper, self.contacts = self.forces()
        a_new = np.empty_like(F)
        a_new[:, :2] = F[:, :2] / self.mass[:, None]
        a_new[:, 1] -= self.g
        a_new[:, 2] = F[:, 2] / self.inertia
        self.time += dt
        a_s = 0.0
        if self.sleeper is not None:
            a_s = (f_sleeper - self.load(self.time)) / self.sleeper["mass"] - self.g
        if self.integrator == "verlet":
            self.v = self.v + 0.5 * dt * (a_new - self.a)
            self.a = a_new
            if self.sleeper is not None:
                self.s[1] += 0.5 * dt * (a_s - self.s[2])
                self.s[2] = a_s
        else:
            self.q, self.v, self.a, self.d = self._gear_correct(self.q, self.v, self.a,
                                                                self.d, a_new)
            if self.sleeper is not None:
                sq, sv, sa, sd = self._gear_correct(self.s[0], self.s[1], self.s[2],
                                                    self.s[3:], a_s)
                self.s = np.array([sq, sv, sa, *sd])

    def _gear_predict(self, q, v, a, d):
        h = self.dt
        d3, d4, d5 = d
        return (q + h * v + h ** 2 / 2 * a + h ** 3 / 6 * d3 + h ** 4 / 24 * d4
                + h ** 5 / 120 * d5,
                v + h * a + h ** 2 / 2 * d3 + h ** 3 / 6 * d4 + h ** 4 / 24 * d5,
                a + h * d3 + h ** 2 / 2 * d4 + h ** 3 / 6 * d5,
                np.array([d3 + h * d4 + h ** 2 / 2 * d5, d4 + h * d5, d5]))

    def _gear_correct(self, q, v, a, d, a_new):
        """Allen and Tildesley's corrector on the scaled derivatives ``h^k/k! x^(k)``: each
        gains ``c_k`` times the scaled acceleration error ``h^2/2 (a_new - a_p)``."""
        h = self.dt
        c = GEAR[self.gear_values]
        r = (h ** 2 / 2) * (a_new - a)
        scale = [1.0, h, h ** 2 / 2, h ** 3 / 6, h ** 4 / 24, h ** 5 / 120]
        derivs = [q, v, a, *d]
        # (the derivatives a scheme does not store have c_k = 0: they stay zero)
        out = [x + c[k] * r / scale[k] for k, x in enumerate(derivs)]
        return out[0], out[1], out[2], np.array(out[3:])
