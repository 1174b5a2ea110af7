"""What a step reads of the bodies: the outlines in the world, the sleeper's rectangle, the
velocities of points on them, and the grains' rotation (``ti.func`` methods of the
:class:`~tigrain.engine.engine.Engine`)."""

import taichi as ti

from ..physics.geometry import perp
from .layout import PARAM

vec2 = ti.math.vec2


class Bodies:
    """The bodies' outlines and kinematics: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def param_of(self, s, k):
        return self.param[s, k]

    @ti.func
    def grain_polygon(self, s, i, origin):
        """Grain i's vertices relative to ``origin`` (a world point), as a (V, 2) matrix."""
        V = ti.static(self.layout.n_vertices)
        c = vec2(self.grain_q[s, i][0], self.grain_q[s, i][1]) - origin
        P = ti.Matrix.zero(float, V, 2)
        for k in ti.static(range(V)):
            p = self.grain_rot[s, i, k] + c
            P[k, 0] = p[0]
            P[k, 1] = p[1]
        return P

    @ti.func
    def sleeper_polygon(self, s, origin, n: ti.template()):
        """The sleeper's rectangle relative to ``origin`` as a CCW n-gon (n >= 4) and its
        centroid: corners (x0, y0), (x1, y0), (x1, y1), then n - 4 vertices collinear on
        the top face (which grains do not touch), then (x0, y1)."""
        y0 = self.sleeper_q_y(s) - origin[1]
        y1 = y0 + self.param[s, PARAM.SLEEPER_H]
        x0 = self.param[s, PARAM.SLEEPER_XL] - origin[0]
        x1 = self.param[s, PARAM.SLEEPER_XR] - origin[0]
        Q = ti.Matrix.zero(float, n, 2)
        Q[0, 0] = x0
        Q[0, 1] = y0
        Q[1, 0] = x1
        Q[1, 1] = y0
        for k in ti.static(range(2, n)):  # (x1, y1) down to (x0, y1)
            Q[k, 0] = x1 + (x0 - x1) * ((k - 2) / (n - 3))
            Q[k, 1] = y1
        return Q, vec2(0.5 * (x0 + x1), 0.5 * (y0 + y1))

    @ti.func
    def sleeper_q_y(self, s):
        """Sleeper height. Whole-vector loads: with Taichi 1.7.4's IR optimisations a
        component load of a vector field element could read a stale value after a
        whole-vector store in the same serial loop (launch-split dependent results)."""
        v = self.sleeper_q[s]
        return v[1]

    @ti.func
    def sleeper_v_y(self, s):
        v = self.sleeper_v[s]
        return v[1]

    @ti.func
    def sleeper_a_y(self, s):
        v = self.sleeper_a[s]
        return v[1]

    @ti.func
    def force_point(self, middle, centroid):
        """Where the contact force acts: the segment's middle (paper) or the overlap centroid."""
        p = middle
        if ti.static(self.layout.force_point == "centroid"):
            p = centroid
        return p

    @ti.func
    def point_velocity(self, s, i, r):
        """Velocity of grain i's material point at offset r from its centroid."""
        v = self.grain_v[s, i]
        return vec2(v[0], v[1]) + v[2] * perp(r)

    @ti.func
    def point_velocity_mean(self, s, i, r, dt):
        """Mean velocity over the step of grain i's point at r: ``v - dt/2 a`` from the
        velocity the forces see (second order for both schemes)."""
        v = self.grain_v[s, i] - 0.5 * dt * self.grain_a[s, i]
        return vec2(v[0], v[1]) + v[2] * perp(r)

    @ti.func
    def rotate(self, s, i):
        """Body-frame vertices of grain i rotated by its angle (relative to its centroid)."""
        th = self.grain_q[s, i][2]
        c = ti.cos(th)
        sn = ti.sin(th)
        for k in ti.static(range(self.layout.n_vertices)):
            b = self.grain_body[s, i, k]
            self.grain_rot[s, i, k] = vec2(c * b[0] - sn * b[1], sn * b[0] + c * b[1])

    @ti.func
    def moved(self, s, i):
        """A bound on how far any vertex of grain i has moved since its neighbour build:
        the centroid's displacement plus the circumradius times the turn (a vertex's chord
        is shorter than its arc)."""
        q = self.grain_q[s, i]
        ref = self.grain_ref[s, i]
        return ((vec2(q[0], q[1]) - vec2(ref[0], ref[1])).norm()
                + self.grain_radius[s, i] * ti.abs(q[2] - ref[2]))
