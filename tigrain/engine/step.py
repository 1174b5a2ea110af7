"""One step of a scene and what it measures: the step itself (contacts, correction, the
sleeper, the clock, the energy exchanges), the energies, the cycle accumulators and the
samples written into ``sample_buf``."""

import taichi as ti

from .layout import AC, ACC_CHANNELS, CH, EA, ENERGY_ACC, FAIL_OVERLAP, PARAM, SAMPLE_CHANNELS

vec2 = ti.math.vec2


class Step:
    """A scene's step and its measurements: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def one_step(self, s, dt):
        """Advance scene s by one step (the scene schedule); returns per-step measurements."""
        t = self.time[s]
        self.predict(s, dt)
        if self.rebuild[s] != 0:
            self.build_neighbours(s)
        z = 0
        zb = 0
        zp = 0
        depth_max = 0.0
        e_visc = 0.0
        e_fric = 0.0
        e_res = 0.0
        t_new = t + dt
        deepest = -1
        for i in range(self.layout.n_grains):
            zi, zbi, zpi, dmi, evi, efi, eri = self.grain_contacts(s, i, dt, t_new)
            z += zi
            zb += zbi
            zp += zpi
            if dmi > depth_max:
                depth_max = dmi
                deepest = i
            e_visc += evi
            e_fric += efi
            e_res += eri
        self.finish_step(s, dt, t_new, e_visc, e_fric, e_res)
        if depth_max > self.param[s, PARAM.MAX_DEPTH]:
            self.set_fail(s, FAIL_OVERLAP, deepest, -1, depth_max)
        return z, zb, zp, depth_max

    @ti.func
    def finish_step(self, s, dt, t_new, e_visc, e_fric, e_res):
        """The end of scene s's step once the grains are corrected (the scene schedule
        corrects them here, the grain schedule in its own launch): the sleeper's
        corrector under the load at ``t_new``, the clock, the energy exchanges."""
        load = self.load_force(s, t_new)
        v_s_before = self.sleeper_v_y(s)
        if ti.static(self.layout.schedule == "grain"):
            self.correct_sleeper(s, dt, load)
        else:
            self.correct(s, dt, load)
        self.time[s] = t_new
        self.steps[s] += 1
        if ti.static(self.layout.energy):
            v_s = 0.5 * (v_s_before + self.sleeper_v_y(s))
            ms = self.param[s, PARAM.SLEEPER_MASS]
            # the load pushes down, v is up positive
            self.energy_acc[s, EA["work_load"]] += -load * v_s * dt
            self.energy_acc[s, EA["work_gravity_sleeper"]] += (
                ms * self.param[s, PARAM.GY] * v_s * dt)
            self.energy_acc[s, EA["dissipated_viscous"]] += e_visc
            self.energy_acc[s, EA["dissipated_friction"]] += e_fric
            self.energy_acc[s, EA["contact_residual"]] += e_res

    @ti.func
    def potential(self, s):
        """Gravitational energy of the grains, -sum m g.x (J; zero at the origin)."""
        g = vec2(self.param[s, PARAM.GX], self.param[s, PARAM.GY])
        e = 0.0
        for i in range(self.layout.n_grains):
            q = self.grain_q[s, i]
            e -= self.grain_mass[s, i] * (g[0] * q[0] + g[1] * q[1])
        return e

    @ti.func
    def elastic(self, s):
        """Elastic energy of the contacts, J: the work stored in each normal spring
        (:meth:`apply_contact`; energy layout) or ``1/2 k_n u_n^2`` without it, plus
        ``1/2 k_t u_t^2``."""
        kn = self.param[s, PARAM.KN]
        kt = self.param[s, PARAM.KT]
        e = 0.0
        for i in range(self.layout.n_grains):
            for k in range(self.contact_count[s, i]):
                if ti.static(self.layout.energy):
                    e += self.contact_work[s, i, k]
                else:
                    d = self.contact_depth[s, i, k]
                    e += 0.5 * kn * d * d
                if ti.static(self.layout.friction):
                    u = self.contact_ut[s, i, k]
                    e += 0.5 * kt * u * u
        return e

    @ti.func
    def kinetic(self, s):
        e = 0.0
        vmax2 = 0.0
        for i in range(self.layout.n_grains):
            v = self.grain_v[s, i]
            v2 = v[0] * v[0] + v[1] * v[1]
            e += 0.5 * self.grain_mass[s, i] * v2 + 0.5 * self.grain_inertia[s, i] * v[2] * v[2]
            vmax2 = ti.max(vmax2, v2)
        return e, ti.sqrt(vmax2)

    @ti.func
    def accumulate_step(self, s, dt, z, zp):
        """Scene s's cycle integrals and peaks after a step (``ACC_CHANNELS``)."""
        a_s = self.sleeper_a_y(s)
        self.acc[s, AC["int_y"]] += self.sleeper_q_y(s) * dt
        self.acc[s, AC["int_permanent"]] += zp * dt
        self.acc[s, AC["int_contacts"]] += z * dt
        self.acc[s, AC["peak_abs_a"]] = ti.max(self.acc[s, AC["peak_abs_a"]], ti.abs(a_s))
        self.acc[s, AC["peak_a"]] = ti.max(self.acc[s, AC["peak_a"]], a_s)
        self.acc[s, AC["min_a"]] = ti.min(self.acc[s, AC["min_a"]], a_s)
        self.acc[s, AC["elapsed"]] += dt
        wt = self.param[s, PARAM.OMEGA] * self.time[s]
        self.acc[s, AC["int_a_sin"]] += a_s * ti.sin(wt) * dt
        self.acc[s, AC["int_a_cos"]] += a_s * ti.cos(wt) * dt

    @ti.func
    def write_sample(self, s, k, z, zb, zp, depth):
        """Sample k of scene s (``SAMPLE_CHANNELS``); z, zb, zp and depth are the last
        step's contact counts and deepest overlap."""
        ke, vmax = self.kinetic(s)
        self.sample_buf[s, k, CH["time"]] = self.time[s]
        self.sample_buf[s, k, CH["sleeper_y"]] = self.sleeper_q_y(s)
        self.sample_buf[s, k, CH["sleeper_v"]] = self.sleeper_v_y(s)
        self.sample_buf[s, k, CH["sleeper_a"]] = self.sleeper_a_y(s)
        self.sample_buf[s, k, CH["force"]] = self.load_force(s, self.time[s])
        self.sample_buf[s, k, CH["contacts"]] = z
        self.sample_buf[s, k, CH["boundary_contacts"]] = zb
        self.sample_buf[s, k, CH["permanent"]] = zp
        self.sample_buf[s, k, CH["kinetic"]] = ke
        self.sample_buf[s, k, CH["v_max"]] = vmax
        self.sample_buf[s, k, CH["depth_max"]] = depth
        if ti.static(self.layout.energy):
            for e in ti.static(range(len(ENERGY_ACC))):
                self.sample_buf[s, k, CH[ENERGY_ACC[e]]] = self.energy_acc[s, e]
            self.sample_buf[s, k, CH["potential"]] = self.potential(s)
            self.sample_buf[s, k, CH["elastic"]] = self.elastic(s)
            v_s = self.sleeper_v_y(s)
            self.sample_buf[s, k, CH["sleeper_kinetic"]] = (
                0.5 * self.param[s, PARAM.SLEEPER_MASS] * v_s * v_s)
