"""Motion: the predictor and corrector of each body (Gear or velocity Verlet,
:mod:`tigrain.physics.integrators`), the set-up's local damping, the load on the sleeper
(``load.form``) and the checks that a grain stays finite and inside the container."""

import taichi as ti

from ..physics.integrators import gear_correct, gear_predict, verlet_correct, verlet_predict
from .layout import FAIL_NAN, FAIL_DOMAIN, PARAM

vec2 = ti.math.vec2
vec3 = ti.math.vec3


class Motion:
    """Integration of the grains and the sleeper, and the load: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def predict(self, s, dt):
        """Predictor of every body of scene s (the scene schedule)."""
        for i in range(self.layout.n_grains):
            self.predict_grain(s, i, dt)
        self.predict_sleeper(s, dt)

    @ti.func
    def predict_grain(self, s, i, dt):
        """Predictor of grain i; also rotates its vertices and clears its force."""
        self.grain_force[s, i] = vec3(0.0)
        if ti.static(self.layout.integrator == "gear"):
            q, v, a, d3, d4, d5 = gear_predict(
                self.grain_q[s, i], self.grain_v[s, i], self.grain_a[s, i],
                self.grain_d3[s, i], self.read_d4(s, i), self.read_d5(s, i), dt)
            self.write_gear_grain(s, i, q, v, a, d3, d4, d5)
        else:
            q, v = verlet_predict(self.grain_q[s, i], self.grain_v[s, i],
                                  self.grain_a[s, i], dt)
            self.grain_q[s, i] = q
            self.grain_v[s, i] = v
        self.rotate(s, i)
        self.grain_move[s, i] = self.moved(s, i)

    @ti.func
    def predict_sleeper(self, s, dt):
        """Predictor of the sleeper; also clears its contact force."""
        self.sleeper_force[s] = 0.0
        if ti.static(self.layout.sleeper):
            if self.param[s, PARAM.SLEEPER_ON] > 0.0:
                if ti.static(self.layout.integrator == "gear"):
                    q, v, a, d3, d4, d5 = gear_predict(
                        self.sleeper_q[s], self.sleeper_v[s], self.sleeper_a[s],
                        self.sleeper_d3[s], self.sleeper_d4[s], self.sleeper_d5[s], dt)
                    self.write_gear_sleeper(s, q, v, a, d3, d4, d5)
                else:
                    q, v = verlet_predict(self.sleeper_q[s], self.sleeper_v[s],
                                          self.sleeper_a[s], dt)
                    self.sleeper_q[s] = q
                    self.sleeper_v[s] = v

    @ti.func
    def write_gear_sleeper(self, s, q, v, a, d3, d4, d5):
        """Store the sleeper's Gear state (the predictor's and the corrector's)."""
        self.sleeper_q[s] = q
        self.sleeper_v[s] = v
        self.sleeper_a[s] = a
        self.sleeper_d3[s] = d3
        self.sleeper_d4[s] = d4
        self.sleeper_d5[s] = d5

    @ti.func
    def read_d4(self, s, i):
        d = vec3(0.0)
        if ti.static(self.layout.gear_values >= 5):
            d = self.grain_d4[s, i]
        return d

    @ti.func
    def read_d5(self, s, i):
        d = vec3(0.0)
        if ti.static(self.layout.gear_values >= 6):
            d = self.grain_d5[s, i]
        return d

    @ti.func
    def write_gear_grain(self, s, i, q, v, a, d3, d4, d5):
        """Store grain i's Gear state (position, velocity, acceleration, higher terms)."""
        self.grain_q[s, i] = q
        self.grain_v[s, i] = v
        self.grain_a[s, i] = a
        self.grain_d3[s, i] = d3
        self.write_d45(s, i, d4, d5)

    @ti.func
    def write_d45(self, s, i, d4, d5):
        if ti.static(self.layout.gear_values >= 5):
            self.grain_d4[s, i] = d4
        if ti.static(self.layout.gear_values >= 6):
            self.grain_d5[s, i] = d5

    @ti.func
    def correct(self, s, dt, load):
        """Corrector of every body of scene s (the scene schedule)."""
        for i in range(self.layout.n_grains):
            self.correct_grain(s, i, dt)
        self.correct_sleeper(s, dt, load)

    @ti.func
    def correct_grain(self, s, i, dt):
        """Grain i's acceleration from its accumulated force, then the corrector; checks
        the state and asks for a neighbour rebuild past half the skin."""
        g = vec2(self.param[s, PARAM.GX], self.param[s, PARAM.GY])
        half_skin2 = (0.5 * self.param[s, PARAM.SKIN]) ** 2
        f = self.grain_force[s, i]
        m = self.grain_mass[s, i]
        a_new = vec3(f[0] / m + g[0], f[1] / m + g[1], f[2] / self.grain_inertia[s, i])
        if ti.static(self.layout.settle_damping):
            a_new = self.local_damping(s, a_new, self.grain_v[s, i])
        if ti.static(self.layout.integrator == "gear"):
            q, v, a, d3, d4, d5 = gear_correct(
                self.grain_q[s, i], self.grain_v[s, i], self.grain_a[s, i],
                self.grain_d3[s, i], self.read_d4(s, i), self.read_d5(s, i), a_new, dt,
                self.layout.gear_values)
            self.write_gear_grain(s, i, q, v, a, d3, d4, d5)
        else:
            self.grain_v[s, i] = verlet_correct(self.grain_v[s, i], self.grain_a[s, i],
                                                a_new, dt)
            self.grain_a[s, i] = a_new
        self.check_grain(s, i)
        q = self.grain_q[s, i]
        ref = self.grain_ref[s, i]
        if (vec2(q[0], q[1]) - vec2(ref[0], ref[1])).norm_sqr() > half_skin2:
            self.rebuild[s] = 1  # (grain schedule: every writer writes 1)

    @ti.func
    def local_damping(self, s, a, v):
        """The acceleration ``a`` of a grain moving at ``v`` under the set-up phases' local
        damping (``protocol.settle_damping``, Cundall's: each component of the
        unbalanced force loses the fraction ``alpha`` of its magnitude against that
        component's velocity), ``a`` itself while ``alpha`` = 0 (loading). A static
        equilibrium (``a`` = 0) is left where it is; a grain oscillating about one keeps
        the fraction ``(1 - alpha) / (1 + alpha)`` of its amplitude a cycle. The sleeper
        is not damped: it carries the prescribed load, and damped it would stay below
        the criterion's speed for longer than ``protocol.hold`` before it lands."""
        alpha = self.param[s, PARAM.DAMP]
        out = a
        if alpha > 0.0:
            for k in ti.static(range(3)):
                if v[k] > 0.0:
                    out[k] = a[k] - alpha * ti.abs(a[k])
                elif v[k] < 0.0:
                    out[k] = a[k] + alpha * ti.abs(a[k])
        return out

    @ti.func
    def correct_sleeper(self, s, dt, load):
        """The sleeper's acceleration from its contact force, the load and gravity, then
        the corrector."""
        if ti.static(self.layout.sleeper):
            if self.param[s, PARAM.SLEEPER_ON] > 0.0:
                g_y = self.param[s, PARAM.GY]
                ms = self.param[s, PARAM.SLEEPER_MASS]
                a_s = vec3(0.0, (self.sleeper_force[s] - load) / ms + g_y, 0.0)
                if ti.static(self.layout.integrator == "gear"):
                    q, v, a, d3, d4, d5 = gear_correct(
                        self.sleeper_q[s], self.sleeper_v[s], self.sleeper_a[s],
                        self.sleeper_d3[s], self.sleeper_d4[s], self.sleeper_d5[s], a_s, dt,
                        self.layout.gear_values)
                    self.write_gear_sleeper(s, q, v, a, d3, d4, d5)
                else:
                    self.sleeper_v[s] = verlet_correct(self.sleeper_v[s], self.sleeper_a[s],
                                                       a_s, dt)
                    self.sleeper_a[s] = a_s

    @ti.func
    def load_force(self, s, t):
        """Downward force on the sleeper while the load is on, N, by ``load.form``
        (``LOAD_FORMS``): ``F0 + dF sin(omega t)`` (sine), ``F0 + dF (1 - cos(omega t)) / 2``
        (haversine) or ``max(0, F0 + dF sin(omega t))`` (clipped); ``F0`` under the static
        load (docs/model.md, "The load")."""
        F = 0.0
        if self.param[s, PARAM.LOAD_ON] > 0.0:
            F0 = self.param[s, PARAM.F0]
            dF = self.param[s, PARAM.DF]
            wt = self.param[s, PARAM.OMEGA] * t
            form = self.param[s, PARAM.LOAD_FORM]
            if form == 1.0:
                F = F0 + 0.5 * dF * (1.0 - ti.cos(wt))
            else:
                F = F0 + dF * ti.sin(wt)
                if form == 2.0:
                    F = ti.max(F, 0.0)
        elif self.param[s, PARAM.SLEEPER_ON] > 0.0:
            F = self.param[s, PARAM.F0]
        return F

    @ti.func
    def check_grain(self, s, i):
        """Flag a non-finite state or a grain outside the container (never clamped)."""
        q = self.grain_q[s, i]
        v = self.grain_v[s, i]
        # (|x| < 1e30) is false for NaN and inf alike
        if not (ti.abs(q[0]) < 1e30 and ti.abs(q[1]) < 1e30 and ti.abs(q[2]) < 1e30
                and ti.abs(v[0]) < 1e30 and ti.abs(v[1]) < 1e30 and ti.abs(v[2]) < 1e30):
            self.set_fail(s, FAIL_NAN, i, -1, 0.0)
        else:
            r = self.grain_radius[s, i]
            w = self.param[s, PARAM.WIDTH]
            if q[0] < -r or q[0] > w + r or q[1] < -r or q[1] > self.param[s, PARAM.HEIGHT]:
                self.set_fail(s, FAIL_DOMAIN, i, -1, q[1])
