"""Contacts: each grain's overlaps with its neighbours and the boundaries, the paper's law
on each (``eqa4``, :mod:`tigrain.physics.contact_law`), the forces and moments on both
bodies, the contact history, and the openings recorded as events.

Concurrent writes: under the scene-serial schedule a scene's forces are summed in a
fixed order by one thread; under the grain schedule a contact's force on the other
body is scattered with an atomic add (order-dependent round-off).
"""

import taichi as ti

from ..physics.contact_law import normal_force, tangential_force
from ..physics.geometry import (cross2, overlap_polygon_halfplane, overlap_polygon_polygon, perp,
                                separated_along)
from .layout import FLOOR, WALL, SYMMETRY, SLEEPER, FAIL_CONTACTS, FAIL_EVENTS, PARAM

vec2 = ti.math.vec2
vec3 = ti.math.vec3


class Contacts:
    """Contact detection, the contact law and the forces: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def set_fail(self, s, code, grain, other, value):
        self.set_fail_at(s, code, grain, other, value, self.steps[s])

    @ti.func
    def set_fail_at(self, s, code, grain, other, value, step):
        """Record scene s's first failure. Grain schedule: threads race for it, and the
        first to take the claim writes the record (one failure, not a mix of two)."""
        if self.fail[s, 0] == 0:
            first = True
            if ti.static(self.layout.schedule == "grain"):
                first = ti.atomic_add(self.fail_claim[s], 1) == 0
            if first:
                self.fail[s, 0] = code
                self.fail[s, 1] = grain
                self.fail[s, 2] = other
                self.fail_step[s] = step
                self.fail_value[s] = value

    @ti.func
    def add_grain_force(self, s, i, f):
        """Add (fx, fy, torque) to grain i: a plain read-modify-write in the scene schedule
        (one thread a scene, a fixed order), an atomic add in the grain schedule."""
        if ti.static(self.layout.schedule == "grain"):
            ti.atomic_add(self.grain_force[s, i], f)
        else:
            fi = self.grain_force[s, i]
            self.grain_force[s, i] = fi + f

    @ti.func
    def add_sleeper_force(self, s, f):
        """Add ``f`` (N, up) to the sleeper's contact force. Scene schedule: a plain
        read-modify-write; ``+=`` on a field is an atomic add, which Taichi's IR optimiser
        reordered against the per-step reset (launch-split dependent results with
        advanced_optimization on). Grain schedule: an atomic add (the reset is in an
        earlier launch)."""
        if ti.static(self.layout.schedule == "grain"):
            ti.atomic_add(self.sleeper_force[s], f)
        else:
            f_s = self.sleeper_force[s]
            self.sleeper_force[s] = f_s + f

    # -- one contact: geometry -> law -> forces on both bodies -----------------------------
    @ti.func
    def apply_contact(self, s, i, j, normal, point, depth, seg, age_old, ut_old, old_energy,
                      mu, m_red, dt, nk):
        """Force of the contact (i, j) at ``point`` (world) with normal from i to j.

        ``j`` is a grain id or ``N + boundary``; ``seg`` is the contact segment's length.
        The normal dashpot, spread uniformly over the segment like the pressure the paper
        assumes, also resists the relative rotation of the two bodies with the moment
        ``gamma_n seg^2 / 12 (w_j - w_i)`` (without it a face resting on a face rocks
        undamped). ``age_old`` is the contact's age before
        this step (< 0 for a new contact), ``ut_old`` its tangential spring (m) and
        ``old_energy`` (energy layout only) its normal spring's stored work (J), overlap
        (m) and normal force (N) at the previous step; the contact is stored in slot
        ``nk`` of grain i. Returns the energy dissipated this
        step (viscous, friction), J, and the force on i (fx, fy, torque). The scene
        schedule adds that force to grain i here; the grain schedule sums grain i's
        contacts in the caller and adds them once (one atomic add a grain, not a
        contact).
        """
        N = ti.static(self.layout.n_grains)
        kn = self.param[s, PARAM.KN]
        kt = self.param[s, PARAM.KT]
        gam_n = self.param[s, PARAM.ALPHA_N] * ti.sqrt(m_red * kn)
        gam_t = self.param[s, PARAM.ALPHA_T] * ti.sqrt(m_red * kt)
        if ti.static(not self.layout.symmetry_dashpot):
            if j == N + SYMMETRY:
                gam_t = 0.0  # with mu = 0 there: no tangential force at all
        ci = vec2(self.grain_q[s, i][0], self.grain_q[s, i][1])
        ri = point - ci
        vi = self.point_velocity(s, i, ri)
        vj = vec2(0.0)
        if j < N:
            cj = vec2(self.grain_q[s, j][0], self.grain_q[s, j][1])
            vj = self.point_velocity(s, j, point - cj)
        elif j == N + SLEEPER:
            sv = self.sleeper_v[s]
            vj = vec2(0.0, sv[1])
        v_rel = vj - vi
        tang = perp(normal)
        v_n = v_rel.dot(normal)
        v_t = v_rel.dot(tang)
        f_n = normal_force(depth, v_n, kn, gam_n)
        f_t = 0.0
        u_t = 0.0
        age = 0.0
        if age_old >= 0.0:
            age = age_old + dt
        w_slip = 0.0
        slip = 0
        if ti.static(self.layout.friction):
            if age_old >= 0.0:
                u_t = ut_old
            f_t, u_t, slip, w_slip = tangential_force(u_t, v_t, f_n, kt, gam_t, mu, dt,
                                                      self.layout.sliding)
        force_j = f_n * normal + f_t * tang  # on j; i gets -force_j
        w_rel = -self.grain_v[s, i][2]
        if j < N:
            w_rel += self.grain_v[s, j][2]
        m_rock = 0.0  # rocking moment of the distributed normal dashpot, on i
        if f_n > 0.0:
            m_rock = gam_n * seg * seg / 12.0 * w_rel
        f_i = -vec3(force_j[0], force_j[1], cross2(ri, force_j) - m_rock)
        if ti.static(self.layout.schedule != "grain"):
            self.add_grain_force(s, i, f_i)
        if j < N:
            cj = vec2(self.grain_q[s, j][0], self.grain_q[s, j][1])
            self.add_grain_force(s, j, vec3(force_j[0], force_j[1],
                                            cross2(point - cj, force_j) - m_rock))
        elif j == N + SLEEPER:
            self.add_sleeper_force(s, force_j[1])
        # store the new slot (the caller has copied old slots out of the way)
        self.contact_other[s, i, nk] = j
        self.contact_age[s, i, nk] = age
        self.contact_point[s, i, nk] = point
        self.contact_fn[s, i, nk] = f_n
        self.contact_ft[s, i, nk] = f_t
        self.contact_depth[s, i, nk] = depth
        if ti.static(self.layout.friction):
            self.contact_ut[s, i, nk] = u_t
        d_visc = 0.0
        d_fric = 0.0
        if ti.static(self.layout.energy):
            # the normal dashpot takes (spring - applied force) v_n: gamma_n v_n^2 while the
            # force is positive, the whole spring power k_n u_n v_n while it is clamped at 0
            # The normal spring's energy is the work its force has done on the approach
            # (u_n = area / segment is not a potential: 1/2 k_n u_n^2 is exact only for
            # face-on-face overlaps; a vertex in a face stores k_n u_n^2). Trapezoids of
            # the spring and of the dashpot force (spring - applied: gamma_n v_n while the
            # force is positive, the whole spring while it is clamped at 0) over the
            # step's normal displacement, as the schemes move the bodies.
            work = 0.0
            u_old = 0.0
            f_old = 0.0
            if age_old >= 0.0:
                work = old_energy[0]
                u_old = old_energy[1]
                f_old = old_energy[2]
            vj_m = vec2(0.0)
            if j < N:
                cj = vec2(self.grain_q[s, j][0], self.grain_q[s, j][1])
                vj_m = self.point_velocity_mean(s, j, point - cj, dt)
            elif j == N + SLEEPER:
                vj_m = vec2(0.0, self.sleeper_v_y(s) - 0.5 * dt * self.sleeper_a_y(s))
            dn = (vj_m - self.point_velocity_mean(s, i, ri, dt)).dot(normal) * dt
            spring = 0.5 * kn * (u_old + depth)
            self.contact_work[s, i, nk] = work - spring * dn
            d_visc = (spring - 0.5 * (f_old + f_n)) * dn + m_rock * w_rel * dt
            if ti.static(self.layout.friction):
                # a capped sliding contact carries mu F_n alone: no dashpot force then
                if ti.static(self.layout.sliding != "capped") or slip == 0:
                    d_visc += gam_t * v_t * v_t * dt
                d_fric = w_slip
        return d_visc, d_fric, f_i

    @ti.func
    def grain_contacts(self, s, i, dt, t_now):
        """Detect and resolve every contact owned by grain i; keep history; log openings.

        Returns (contacts with grains, contacts with boundaries, permanent, deepest
        penetration, dissipated viscous, dissipated friction, normal work left by the
        contacts that opened).
        """
        N = ti.static(self.layout.n_grains)
        K = ti.static(self.layout.contacts_per_grain)
        # the old contact list, copied out so that slots can be rewritten in place
        old_j = ti.Vector([-1] * K, dt=ti.i32)
        old_used = ti.Vector([0] * K, dt=ti.i32)
        n_old = self.contact_count[s, i]
        for k in range(n_old):
            old_j[k] = self.contact_other[s, i, k]
        # old history values, copied too (they are overwritten slot by slot); a feature
        # that is off keeps a one-slot placeholder (every local is zeroed each step)
        KF = ti.static(K if self.layout.friction else 1)
        KE = ti.static(K if self.layout.energy else 1)
        KO = ti.static(K if self.layout.openings else 1)
        old_age = ti.Vector.zero(float, K)
        old_ut = ti.Vector.zero(float, KF)
        old_work = ti.Matrix.zero(float, KE, 3)  # stored work, overlap, normal force
        old_pt = ti.Matrix.zero(float, KO, 2)
        for k in range(n_old):
            old_age[k] = self.contact_age[s, i, k]
            if ti.static(self.layout.friction):
                old_ut[k] = self.contact_ut[s, i, k]
            if ti.static(self.layout.energy):
                old_work[k, 0] = self.contact_work[s, i, k]
                old_work[k, 1] = self.contact_depth[s, i, k]
                old_work[k, 2] = self.contact_fn[s, i, k]
            if ti.static(self.layout.openings):
                p = self.contact_point[s, i, k]
                old_pt[k, 0] = p[0]
                old_pt[k, 1] = p[1]
        ci = vec2(self.grain_q[s, i][0], self.grain_q[s, i][1])
        P = self.grain_polygon(s, i, ci)
        m_i = self.grain_mass[s, i]
        r_i = self.grain_radius[s, i]
        perm_age = self.param[s, PARAM.PERM_AGE]
        nk = 0
        z = 0
        zb = 0
        zp = 0
        depth_max = 0.0
        e_visc = 0.0
        e_fric = 0.0
        f_own = vec3(0.0)  # grain schedule: the force of i's own contacts on it
        mu = self.param[s, PARAM.MU]
        # ---- candidates: 0..nbr_count-1 neighbours, then the 4 boundaries -----------------
        # A short first pass lists the candidates that the cheap tests let through, in
        # order: a pair apart at the build by more than its grains have moved since
        # (pair_gap), or whose circumcircles do not meet; a boundary out of reach. The
        # contact loop below, a large body, then runs for those alone (about 1.6 a grain of
        # a settled bed, against 3.7 listed pairs and 4 boundaries).
        n_nbr = self.nbr_count[s, i]
        move_i = self.grain_move[s, i]
        V = ti.static(self.layout.n_vertices)
        W = ti.static(max(V, 4))  # the sleeper as a W-gon: one polygon call site if W == V
        NC = ti.static(self.layout.neighbours_per_grain + 4)
        cand = ti.Vector([0] * NC, dt=ti.i32)  # candidate c: neighbour c, or n_nbr + boundary
        n_cand = 0
        for c in range(n_nbr):
            j = self.nbr[s, i, c]
            if ti.static(not self.layout.pair_gaps) or (
                    move_i + self.grain_move[s, j] >= self.nbr_gap[s, i, c]):
                cj = vec2(self.grain_q[s, j][0], self.grain_q[s, j][1])
                reach = r_i + self.grain_radius[s, j]
                if (cj - ci).norm_sqr() < reach * reach:
                    cand[n_cand] = c
                    n_cand += 1
        if ci[1] - r_i < 0.0:
            cand[n_cand] = n_nbr + FLOOR
            n_cand += 1
        if ci[0] + r_i > self.param[s, PARAM.WIDTH]:
            cand[n_cand] = n_nbr + WALL
            n_cand += 1
        if ci[0] - r_i < 0.0:
            cand[n_cand] = n_nbr + SYMMETRY
            n_cand += 1
        if ti.static(self.layout.sleeper):
            if self.param[s, PARAM.SLEEPER_ON] > 0.0:
                if ci[1] + r_i > self.sleeper_q_y(s) and ci[0] - r_i < self.param[
                        s, PARAM.SLEEPER_XR]:
                    cand[n_cand] = n_nbr + SLEEPER
                    n_cand += 1
        for t in range(n_cand):
            c = cand[t]
            # Each geometry function has one call site in this loop (an inlined overlap
            # is a lot of code, and the step ran faster with less of it:
            # docs/performance.md): the candidate picks the polygon or the wall, the
            # calls follow.
            j = -1
            area = 0.0
            normal = vec2(0.0)
            point = vec2(0.0)
            depth = 0.0
            seg = 0.0
            m_red = m_i
            mu_c = mu
            polygon = False  # polygon-polygon against Q, centroid cq
            halfplane = False  # against the wall region dot(normal, p) >= wall_c
            Q = ti.Matrix.zero(float, V, 2)
            cq = vec2(0.0)
            reach2 = 0.0  # the squared circumradii of the pair, summed (the screen's scale)
            wall_c = 0.0
            sleeper = False
            if c < n_nbr:
                # the circumcircles meet (first pass); then the line of centroids
                j = self.nbr[s, i, c]
                cj = vec2(self.grain_q[s, j][0], self.grain_q[s, j][1])
                r_j = self.grain_radius[s, j]
                Q = self.grain_polygon(s, j, ci)
                cq = cj - ci
                reach2 = r_i * r_i + r_j * r_j
                polygon = not separated_along(P, Q, cq)
                if polygon:
                    m_j = self.grain_mass[s, j]
                    m_red = m_i * m_j / (m_i + m_j)
            else:
                b = c - n_nbr
                j = N + b
                mu_c = self.param[s, PARAM.MU_WALL]
                if b == FLOOR:
                    halfplane = True
                    normal = vec2(0.0, -1.0)
                    wall_c = ci[1]  # region -y >= y_c  <=>  world y <= 0
                elif b == WALL:
                    halfplane = True
                    normal = vec2(1.0, 0.0)
                    wall_c = self.param[s, PARAM.WIDTH] - ci[0]
                elif b == SYMMETRY:
                    mu_c = 0.0
                    halfplane = True
                    normal = vec2(-1.0, 0.0)
                    wall_c = ci[0]
                else:
                    sleeper = True
                    if ti.static(W == V):
                        Q, cq = self.sleeper_polygon(s, ci, W)
                        reach2 = r_i * r_i + (vec2(Q[0, 0], Q[0, 1]) - cq).norm_sqr()
                        polygon = True
            if polygon:
                area, normal, mid, cen, seg, depth = overlap_polygon_polygon(P, Q, cq,
                                                                             reach2)
                point = self.force_point(mid, cen)
            elif halfplane:
                area, mid, cen, seg, depth = overlap_polygon_halfplane(P, normal, wall_c)
                point = self.force_point(mid, cen)
            if ti.static(W != V):
                if sleeper:
                    R, cr = self.sleeper_polygon(s, ci, W)
                    area, normal, mid, cen, seg, depth = overlap_polygon_polygon(
                        P, R, cr, r_i * r_i + (vec2(R[0, 0], R[0, 1]) - cr).norm_sqr())
                    point = self.force_point(mid, cen)
            if area > 0.0 and depth > 0.0:
                if nk >= K:
                    self.set_fail(s, FAIL_CONTACTS, i, j, 0.0)
                else:
                    age_old = -1.0
                    ut_old = 0.0
                    old_energy = vec3(0.0)
                    for k in range(n_old):
                        if old_j[k] == j:
                            old_used[k] = 1
                            age_old = old_age[k]
                            if ti.static(self.layout.friction):
                                ut_old = old_ut[k]
                            if ti.static(self.layout.energy):
                                old_energy = vec3(old_work[k, 0], old_work[k, 1],
                                                  old_work[k, 2])
                    dv, df, f_i = self.apply_contact(s, i, j, normal, point + ci, depth,
                                                     seg, age_old, ut_old, old_energy, mu_c,
                                                     m_red, dt, nk)
                    f_own += f_i
                    e_visc += dv
                    e_fric += df
                    age = self.contact_age[s, i, nk]
                    if j < N:
                        z += 1
                        if age > perm_age:
                            zp += 1
                    else:
                        zb += 1
                    depth_max = ti.max(depth_max, depth)
                    nk += 1
        if ti.static(self.layout.schedule == "grain"):
            self.add_grain_force(s, i, f_own)
        self.contact_count[s, i] = nk
        for k in range(nk, n_old):
            self.contact_other[s, i, k] = -1
        e_res = 0.0
        if ti.static(self.layout.energy):
            # An opened contact takes its tangential spring energy with it (friction), and
            # what its normal spring still holds of the work done on it: ~0 for a
            # potential force, but u_n = area / segment at the segment's middle is not
            # one, so a long-lived contact of a turning grain ends with a residual (the
            # law's own non-conservative work: contact_residual, not an error).
            for k in range(n_old):
                if old_used[k] == 0:
                    e_res += old_work[k, 0]
                    if ti.static(self.layout.friction):
                        e_fric += 0.5 * self.param[s, PARAM.KT] * old_ut[k] * old_ut[k]
        # ---- openings: old contacts not found again ---------------------------------------
        if ti.static(self.layout.openings):
            for k in range(n_old if self.param[s, PARAM.EVENTS_ON] > 0.0 else 0):
                if old_used[k] == 0:
                    # grain schedule: the slot is taken with an atomic add (the order of
                    # one step's openings depends on the threads)
                    e = 0
                    if ti.static(self.layout.schedule == "grain"):
                        e = ti.atomic_add(self.event_count[s], 1)
                    else:
                        e = self.event_count[s]
                    if e < self.layout.openings_capacity:
                        self.event_time[s, e] = t_now
                        self.event_point[s, e] = vec2(old_pt[k, 0], old_pt[k, 1])
                        self.event_pair[s, e] = ti.Vector([i, old_j[k]], dt=ti.i32)
                        if ti.static(self.layout.schedule != "grain"):
                            self.event_count[s] = e + 1
                    else:
                        self.set_fail(s, FAIL_EVENTS, i, old_j[k], 0.0)
        return z, zb, zp, depth_max, e_visc, e_fric, e_res
