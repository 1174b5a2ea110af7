"""The Engine: Taichi fields with a leading scene axis and the kernels that advance them.

One ``Engine`` per process (each ``ti.data_oriented`` instance compiles its own kernels):
its :class:`Layout` holds every compile-time choice (sizes, integrator, which features
exist); every physical parameter (stiffness, friction, damping, load, frequency, time
step, geometry) is a run-time value in a per-scene field, so a batch of scenes that
differ in them shares one compilation.

Two schedules drive one set of physics functions (``Layout.schedule``):

* *scene-serial* (``"scene"``): one launch advances every scene by a whole frame interval
  (thousands of steps); the top-level loop runs over scenes (one thread each) and
  everything inside is serial, so forces are accumulated in a fixed order without
  atomics and the result is deterministic and independent of the batch it runs in. Small
  scenes on a CPU need it: a launch costs more than a step (``shared/design/platform.md``).
* *grain-parallel* (``"grain"``): a launch a stage of a step (predict, neighbour cells,
  neighbour lists, contacts, correct, the scene's bodies), each a parallel loop over
  (scene, grain). Contact forces are scattered onto both bodies with atomic adds, so the
  order of a grain's force sum depends on the threads: results agree with the
  scene-serial schedule to round-off, and round-off grows as a granular packing's
  dynamics do. For large scenes and GPUs.

Bodies and ids: grains ``0..N-1``; boundaries ``N + FLOOR`` (y = 0), ``N + WALL``
(x = R), ``N + SYMMETRY`` (x = 0, frictionless), ``N + SLEEPER``. A contact is owned by
its lower id (the grain), which keeps its tangential spring and age from step to step.
"""


import math
from dataclasses import dataclass

import numpy as np
import taichi as ti
from taichi.lang.util import to_numpy_type

from . import runtime
from .physics.contact_law import normal_force, tangential_force
from .physics.geometry import (cross2, edge_separation, overlap_polygon_halfplane,
                       overlap_polygon_polygon, perp, separated_along)
from .physics.integrators import gear_correct, gear_predict, verlet_correct, verlet_predict

vec2 = ti.math.vec2
vec3 = ti.math.vec3

FLOOR, WALL, SYMMETRY, SLEEPER = 0, 1, 2, 3
BOUNDARY_NAMES = ("floor", "side wall", "symmetry plane", "sleeper")

# failure codes written by the kernels (0 = fine)
FAIL_NAN, FAIL_DOMAIN, FAIL_OVERLAP, FAIL_CONTACTS, FAIL_NEIGHBOURS, FAIL_CELLS, \
    FAIL_EVENTS = range(1, 8)
FAILURES = {
    FAIL_NAN: ("a non-finite position or velocity",
               "the time step is too large for the contact stiffness (lower solver.dt or "
               "raise contact.c_n)"),
    FAIL_DOMAIN: ("a grain left the container",
                  "an explosion (lower solver.dt) or a container too low (container.height)"),
    FAIL_OVERLAP: ("an overlap beyond solver.max_overlap x r_min",
                   "contacts too soft for the load (lower contact.c_n) or a time step too "
                   "large (lower solver.dt)"),
    FAIL_CONTACTS: ("more contacts on one grain than solver.contacts_per_grain",
                    "raise solver.contacts_per_grain"),
    FAIL_NEIGHBOURS: ("more neighbours than solver.neighbours_per_grain",
                      "raise solver.neighbours_per_grain or lower solver.skin"),
    FAIL_CELLS: ("more grains in one neighbour-grid cell than its capacity",
                 "grains are piled far too densely (an explosion); lower solver.dt"),
    FAIL_EVENTS: ("more contact openings in one frame than record.openings_capacity",
                  "raise record.openings_capacity or record.frames_per_cycle"),
}

#: Channels written once per sample, in this order, into ``Engine.sample_buf``.
SAMPLE_CHANNELS = (
    "time", "sleeper_y", "sleeper_v", "sleeper_a", "force", "contacts", "boundary_contacts",
    "permanent", "kinetic", "v_max", "depth_max",
    "work_load", "work_gravity_sleeper", "dissipated_viscous", "dissipated_friction",
    "contact_residual", "potential", "elastic", "sleeper_kinetic",
)
CH = {name: k for k, name in enumerate(SAMPLE_CHANNELS)}
#: Cumulative energy exchanges, in ``Engine.energy_acc``'s column order; each is sampled
#: into the sample channel of the same name.
ENERGY_ACC = ("work_load", "work_gravity_sleeper", "dissipated_viscous",
              "dissipated_friction", "contact_residual")
EA = {name: k for k, name in enumerate(ENERGY_ACC)}
#: Per-scene accumulators since the last reset (cycle integrals and peaks).
ACC_CHANNELS = ("int_y", "int_permanent", "int_contacts", "peak_abs_a", "peak_a", "min_a",
                "elapsed", "int_a_sin", "int_a_cos")
AC = {name: k for k, name in enumerate(ACC_CHANNELS)}
ACC_STRIDE = 16  # row length of Engine.acc (a multiple of a cache line)
SCENE_PAD = 1024  # loop iterations a scene in the batch kernels (see Engine.advance)
N_PARAMS = 27  # length of a scene's row of run-time parameters (Engine.P_*)
#: ``load.form`` -> its code in ``Engine.P_LOAD_FORM`` (0 is the printed sine: a checkpoint
#: written before the key existed reads back as a sine load).
LOAD_FORMS = {"sine": 0, "haversine": 1, "clipped": 2}


@dataclass(frozen=True)
class Layout:
    """Compile-time shape and feature set of an Engine."""

    n_scenes: int
    n_grains: int
    n_vertices: int = 6
    contacts_per_grain: int = 16
    neighbours_per_grain: int = 24
    cells_x: int = 8
    cells_y: int = 64
    cell_capacity: int = 16
    integrator: str = "verlet"
    gear_values: int = 5
    friction: bool = True
    sliding: str = "paper"
    force_point: str = "centroid"
    sleeper: bool = True
    energy: bool = False
    openings: bool = True
    openings_capacity: int = 100000
    sample_capacity: int = 16
    schedule: str = "scene"  # "scene" (scene-serial) or "grain" (grain-parallel)
    pair_gaps: bool = True  # skip pairs apart since the build (Engine.pair_gap); tests: off
    settle_damping: bool = False  # local damping compiled in (protocol.settle_damping > 0)
    symmetry_dashpot: bool = True  # the symmetry plane's tangential dashpot (docs/model.md)


#: Per-step statistics a grain-parallel step gathers per scene (``Engine.step_stat``).
STEP_STATS = ("contacts", "boundary_contacts", "permanent", "depth_max", "dissipated_viscous",
              "dissipated_friction", "contact_residual")
SS = {name: k for k, name in enumerate(STEP_STATS)}
N_STEP_STATS = len(STEP_STATS)


@ti.data_oriented
class Engine:
    """Fields and kernels for ``layout.n_scenes`` independent scenes of equal grain count."""

    def __init__(self, layout: Layout):
        self.layout = L = layout
        # host reads by serial copies (Engine.read) on the CPU backends
        self.serial_reads = runtime.arch_in_use() in ("x64", "arm64")
        S, N, V, K, NB = (L.n_scenes, L.n_grains, L.n_vertices, L.contacts_per_grain,
                          L.neighbours_per_grain)
        f = float  # the default real type chosen at ti.init (f64 or f32)
        # -- run-time parameters, per scene --------------------------------------------
        self.param = ti.field(f, shape=(S, N_PARAMS))
        # -- grain geometry and mass ------------------------------------------------------
        self.grain_body = ti.Vector.field(2, f, shape=(S, N, V))  # body-frame vertices, m
        self.grain_rot = ti.Vector.field(2, f, shape=(S, N, V))  # rotated, relative to centroid
        self.grain_mass = ti.field(f, shape=(S, N))  # kg
        self.grain_inertia = ti.field(f, shape=(S, N))  # kg m2
        self.grain_radius = ti.field(f, shape=(S, N))  # circumradius about the centroid, m
        # -- grain state: q = (x, y, angle) and derivatives (unscaled) -----------------------
        self.grain_q = ti.Vector.field(3, f, shape=(S, N))
        self.grain_v = ti.Vector.field(3, f, shape=(S, N))
        self.grain_a = ti.Vector.field(3, f, shape=(S, N))
        gear = L.integrator == "gear"
        hd = (S, N) if gear else (1, 1)
        self.grain_d3 = ti.Vector.field(3, f, shape=hd)
        self.grain_d4 = ti.Vector.field(3, f, shape=hd if L.gear_values >= 5 else (1, 1))
        self.grain_d5 = ti.Vector.field(3, f, shape=hd if L.gear_values >= 6 else (1, 1))
        self.grain_force = ti.Vector.field(3, f, shape=(S, N))  # fx, fy, torque
        self.grain_ref = ti.Vector.field(3, f, shape=(S, N))  # (x, y, angle) at neighbour build
        # bound on any vertex's displacement since the neighbour build, m (each step)
        self.grain_move = ti.field(f, shape=(S, N))
        # -- per-scene scalars written every step: one padded struct a scene ---------------
        # (scene-major arrays of them would put neighbouring scenes in one cache line,
        # and the threads of a batch would fight over it every step)
        # sleeper: vertical coordinate in component 1 of a vec3
        self.sleeper_q = ti.Vector.field(3, f)
        self.sleeper_v = ti.Vector.field(3, f)
        self.sleeper_a = ti.Vector.field(3, f)
        self.sleeper_d3 = ti.Vector.field(3, f)
        self.sleeper_d4 = ti.Vector.field(3, f)
        self.sleeper_d5 = ti.Vector.field(3, f)
        self.sleeper_force = ti.field(f)  # contact force from grains, up, N
        self.rebuild = ti.field(ti.i32)
        self.rebuilds = ti.field(ti.i64)
        self.time = ti.field(ti.f64)  # s (always f64: phase of the load)
        self.steps = ti.field(ti.i64)
        self.fail_step = ti.field(ti.i64)
        self.fail_value = ti.field(f)
        self.event_count = ti.field(ti.i32)
        self.acc = ti.field(ti.f64)  # (S, ACC_STRIDE): ACC_CHANNELS, then padding
        self.energy_acc = ti.field(ti.f64)  # (S, len(ENERGY_ACC))
        self.fail = ti.field(ti.i32)  # (S, 3): code, grain, other
        self.fail_claim = ti.field(ti.i32)  # grain schedule: threads that tried to fail s
        self.sample_steps = ti.field(ti.i32)  # grain schedule: steps of the current sample
        self.step_on = ti.field(ti.i32)  # grain schedule: scene s takes the current step
        self.step_stat = ti.field(f)  # (S, len(STEP_STATS)): the current step's sums
        self._pad = ti.Vector.field(8, ti.f64)  # a cache line between two scenes' structs
        scene = ti.root.dense(ti.i, S)
        scene.place(self.time, self.steps, self.sleeper_q, self.sleeper_v, self.sleeper_a,
                    self.sleeper_d3, self.sleeper_d4, self.sleeper_d5, self.sleeper_force,
                    self.rebuild, self.rebuilds, self.fail_step, self.fail_value,
                    self.event_count, self.fail_claim, self.sample_steps, self.step_on)
        scene.dense(ti.j, ACC_STRIDE).place(self.acc)
        scene.dense(ti.j, N_STEP_STATS).place(self.step_stat)
        scene.dense(ti.j, len(ENERGY_ACC)).place(self.energy_acc)
        scene.dense(ti.j, 3).place(self.fail)
        scene.place(self._pad)
        # -- contacts owned by grain i: slot k -------------------------------------------
        self.contact_other = ti.field(ti.i32, shape=(S, N, K))  # -1 empty
        self.contact_count = ti.field(ti.i32, shape=(S, N))
        self.contact_ut = ti.field(f, shape=(S, N, K) if L.friction else (1, 1, 1))
        # work stored in the normal spring since the contact formed, J (energy layout)
        self.contact_work = ti.field(f, shape=(S, N, K) if L.energy else (1, 1, 1))
        self.contact_age = ti.field(f, shape=(S, N, K))  # s since formed
        self.contact_point = ti.Vector.field(2, f, shape=(S, N, K))  # world, m
        self.contact_fn = ti.field(f, shape=(S, N, K))  # N
        self.contact_ft = ti.field(f, shape=(S, N, K))  # N
        self.contact_depth = ti.field(f, shape=(S, N, K))  # m
        # -- neighbour list and cell grid ---------------------------------------------------
        self.nbr = ti.field(ti.i32, shape=(S, N, NB))
        self.nbr_count = ti.field(ti.i32, shape=(S, N))
        # a pair's separation at the build, less a margin (< 0: touching), m
        self.nbr_gap = ti.field(f, shape=(S, N, NB))
        self.cell_count = ti.field(ti.i32, shape=(S, L.cells_x, L.cells_y))
        self.cell_item = ti.field(ti.i32, shape=(S, L.cells_x, L.cells_y, L.cell_capacity))
        # -- measurements ------------------------------------------------------------------
        self.sample_buf = ti.field(ti.f64, shape=(S, L.sample_capacity, len(SAMPLE_CHANNELS)))
        E = L.openings_capacity if L.openings else 1
        self.event_time = ti.field(ti.f64, shape=(S, E))
        self.event_point = ti.Vector.field(2, f, shape=(S, E))
        self.event_pair = ti.Vector.field(2, ti.i32, shape=(S, E))

    # ==================================================================================
    # run-time parameters: one row of ``param`` a scene (written by the host)
    # ==================================================================================
    P_DT, P_KN, P_KT, P_MU, P_MU_WALL, P_ALPHA_N, P_ALPHA_T, P_GX, P_GY, P_WIDTH, \
        P_HEIGHT, P_F0, P_DF, P_OMEGA, P_LOAD_ON, P_SLEEPER_ON, P_SLEEPER_MASS, \
        P_SLEEPER_XL, P_SLEEPER_XR, P_SLEEPER_H, P_SKIN, P_CELL, P_MAX_DEPTH, \
        P_PERM_AGE, P_EVENTS_ON, P_DAMP, P_LOAD_FORM = range(N_PARAMS)

    # ==================================================================================
    # physics building blocks (ti.func) — shared by every schedule
    # ==================================================================================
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
        y1 = y0 + self.param[s, Engine.P_SLEEPER_H]
        x0 = self.param[s, Engine.P_SLEEPER_XL] - origin[0]
        x1 = self.param[s, Engine.P_SLEEPER_XR] - origin[0]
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

    # -- neighbour list (cell grid, O(N)) -----------------------------------------------
    @ti.func
    def grain_cell(self, s, i):
        """The cell grid's (column, row) of grain i's centroid (clamped to the grid)."""
        cell = self.param[s, Engine.P_CELL]
        q = self.grain_q[s, i]
        cx = ti.min(ti.max(int(ti.floor(q[0] / cell)), 0), self.layout.cells_x - 1)
        cy = ti.min(ti.max(int(ti.floor(q[1] / cell)), 0), self.layout.cells_y - 1)
        return cx, cy

    @ti.func
    def bin_grain(self, s, i):
        """Put grain i in its cell (the cells were cleared) and keep its position.

        Grain schedule: the cell's slot is taken with an atomic add, so the order of a
        cell's items, hence of the neighbour lists, depends on the threads."""
        cx, cy = self.grain_cell(s, i)
        k = 0
        if ti.static(self.layout.schedule == "grain"):
            k = ti.atomic_add(self.cell_count[s, cx, cy], 1)
        else:
            k = self.cell_count[s, cx, cy]
        if k < self.layout.cell_capacity:
            self.cell_item[s, cx, cy, k] = i
            if ti.static(self.layout.schedule != "grain"):
                self.cell_count[s, cx, cy] = k + 1
        else:
            self.set_fail(s, FAIL_CELLS, i, k, 0.0)
        self.grain_ref[s, i] = self.grain_q[s, i]
        self.grain_move[s, i] = 0.0

    @ti.func
    def pair_gap(self, s, i, j, ci):
        """The gap of grains i and j that the contact loop may trust until the next build,
        m: their separation on the edge normals of both (a lower bound on their distance,
        separating-axis theorem), less a margin of 1e-9 of the two circumradii; < 0 when
        they touch or nearly do. The margin is far above the rounding of the projections
        and of the overlap's clipping: while the two grains' vertices have moved less than
        this in all (:meth:`moved`), the overlap would find no contact, so skipping the
        pair changes no result."""
        P = self.grain_polygon(s, i, ci)
        Q = self.grain_polygon(s, j, ci)
        gap = ti.max(edge_separation(P, Q), edge_separation(Q, P))
        return gap - 1e-9 * (self.grain_radius[s, i] + self.grain_radius[s, j])

    @ti.func
    def list_neighbours(self, s, i):
        """Grain i's neighbour list: grains j > i of the 3 x 3 cells around it within the
        two circumradii and the skin (each pair listed once, by its lower id), with each
        pair's gap (:meth:`pair_gap`; the rotations must be current)."""
        skin = self.param[s, Engine.P_SKIN]
        q = self.grain_q[s, i]
        ci = vec2(q[0], q[1])
        cx, cy = self.grain_cell(s, i)
        n = 0
        for dx, dy in ti.static(ti.ndrange((-1, 2), (-1, 2))):
            x = cx + dx
            y = cy + dy
            if 0 <= x < self.layout.cells_x and 0 <= y < self.layout.cells_y:
                # (an overfull cell has failed the run; its count may pass the capacity)
                for m in range(ti.min(self.cell_count[s, x, y], self.layout.cell_capacity)):
                    j = self.cell_item[s, x, y, m]
                    if j > i:
                        qj = self.grain_q[s, j]
                        reach = self.grain_radius[s, i] + self.grain_radius[s, j] + skin
                        if (vec2(qj[0], qj[1]) - ci).norm_sqr() < reach * reach:
                            if n < self.layout.neighbours_per_grain:
                                self.nbr[s, i, n] = j
                                self.nbr_gap[s, i, n] = self.pair_gap(s, i, j, ci)
                                n += 1
                            else:
                                self.set_fail(s, FAIL_NEIGHBOURS, i, j, 0.0)
        self.nbr_count[s, i] = n

    @ti.func
    def build_neighbours(self, s):
        """Scene s's cell grid and neighbour lists, serially (the scene schedule)."""
        for cx, cy in ti.ndrange(self.layout.cells_x, self.layout.cells_y):
            self.cell_count[s, cx, cy] = 0
        for i in range(self.layout.n_grains):
            self.bin_grain(s, i)
        self.rebuild[s] = 0
        for i in range(self.layout.n_grains):
            self.list_neighbours(s, i)
        self.rebuilds[s] += 1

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
        kn = self.param[s, Engine.P_KN]
        kt = self.param[s, Engine.P_KT]
        gam_n = self.param[s, Engine.P_ALPHA_N] * ti.sqrt(m_red * kn)
        gam_t = self.param[s, Engine.P_ALPHA_T] * ti.sqrt(m_red * kt)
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
        perm_age = self.param[s, Engine.P_PERM_AGE]
        nk = 0
        z = 0
        zb = 0
        zp = 0
        depth_max = 0.0
        e_visc = 0.0
        e_fric = 0.0
        f_own = vec3(0.0)  # grain schedule: the force of i's own contacts on it
        mu = self.param[s, Engine.P_MU]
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
        if ci[0] + r_i > self.param[s, Engine.P_WIDTH]:
            cand[n_cand] = n_nbr + WALL
            n_cand += 1
        if ci[0] - r_i < 0.0:
            cand[n_cand] = n_nbr + SYMMETRY
            n_cand += 1
        if ti.static(self.layout.sleeper):
            if self.param[s, Engine.P_SLEEPER_ON] > 0.0:
                if ci[1] + r_i > self.sleeper_q_y(s) and ci[0] - r_i < self.param[
                        s, Engine.P_SLEEPER_XR]:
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
                mu_c = self.param[s, Engine.P_MU_WALL]
                if b == FLOOR:
                    halfplane = True
                    normal = vec2(0.0, -1.0)
                    wall_c = ci[1]  # region -y >= y_c  <=>  world y <= 0
                elif b == WALL:
                    halfplane = True
                    normal = vec2(1.0, 0.0)
                    wall_c = self.param[s, Engine.P_WIDTH] - ci[0]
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
                        e_fric += 0.5 * self.param[s, Engine.P_KT] * old_ut[k] * old_ut[k]
        # ---- openings: old contacts not found again ---------------------------------------
        if ti.static(self.layout.openings):
            for k in range(n_old if self.param[s, Engine.P_EVENTS_ON] > 0.0 else 0):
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

    # -- integration of all bodies ---------------------------------------------------------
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
            if self.param[s, Engine.P_SLEEPER_ON] > 0.0:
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
        g = vec2(self.param[s, Engine.P_GX], self.param[s, Engine.P_GY])
        half_skin2 = (0.5 * self.param[s, Engine.P_SKIN]) ** 2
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
        alpha = self.param[s, Engine.P_DAMP]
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
            if self.param[s, Engine.P_SLEEPER_ON] > 0.0:
                g_y = self.param[s, Engine.P_GY]
                ms = self.param[s, Engine.P_SLEEPER_MASS]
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
        if self.param[s, Engine.P_LOAD_ON] > 0.0:
            F0 = self.param[s, Engine.P_F0]
            dF = self.param[s, Engine.P_DF]
            wt = self.param[s, Engine.P_OMEGA] * t
            form = self.param[s, Engine.P_LOAD_FORM]
            if form == 1.0:
                F = F0 + 0.5 * dF * (1.0 - ti.cos(wt))
            else:
                F = F0 + dF * ti.sin(wt)
                if form == 2.0:
                    F = ti.max(F, 0.0)
        elif self.param[s, Engine.P_SLEEPER_ON] > 0.0:
            F = self.param[s, Engine.P_F0]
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
            w = self.param[s, Engine.P_WIDTH]
            if q[0] < -r or q[0] > w + r or q[1] < -r or q[1] > self.param[s, Engine.P_HEIGHT]:
                self.set_fail(s, FAIL_DOMAIN, i, -1, q[1])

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
        if depth_max > self.param[s, Engine.P_MAX_DEPTH]:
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
            ms = self.param[s, Engine.P_SLEEPER_MASS]
            # the load pushes down, v is up positive
            self.energy_acc[s, EA["work_load"]] += -load * v_s * dt
            self.energy_acc[s, EA["work_gravity_sleeper"]] += (
                ms * self.param[s, Engine.P_GY] * v_s * dt)
            self.energy_acc[s, EA["dissipated_viscous"]] += e_visc
            self.energy_acc[s, EA["dissipated_friction"]] += e_fric
            self.energy_acc[s, EA["contact_residual"]] += e_res

    @ti.func
    def potential(self, s):
        """Gravitational energy of the grains, -sum m g.x (J; zero at the origin)."""
        g = vec2(self.param[s, Engine.P_GX], self.param[s, Engine.P_GY])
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
        kn = self.param[s, Engine.P_KN]
        kt = self.param[s, Engine.P_KT]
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

    # ==================================================================================
    # kernels (schedules)
    # ==================================================================================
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
        wt = self.param[s, Engine.P_OMEGA] * self.time[s]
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
                0.5 * self.param[s, Engine.P_SLEEPER_MASS] * v_s * v_s)

    @ti.func
    def advance_scene(self, s, n_samples, n_steps):
        """Advance scene s by ``n_samples`` samples of ``n_steps`` steps each."""
        dt = self.param[s, Engine.P_DT]
        for k in range(n_samples):
            z = 0
            zb = 0
            zp = 0
            depth = 0.0
            for _ in range(n_steps):
                if self.fail[s, 0] == 0:
                    z, zb, zp, depth = self.one_step(s, dt)
                    self.accumulate_step(s, dt, z, zp)
            self.write_sample(s, k, z, zb, zp, depth)

    def advance(self, n_samples: int, steps_per_sample: np.ndarray) -> None:
        """Advance every scene by ``n_samples`` samples of ``steps_per_sample[s]`` steps
        (int32, one a scene; 0 leaves a scene as it is) with the layout's schedule."""
        if self.layout.schedule == "grain":
            self.advance_grains(n_samples, steps_per_sample)
        else:
            self.advance_scenes(n_samples, steps_per_sample)

    @ti.kernel
    def advance_scenes(self, n_samples: ti.i32,
                       steps_per_sample: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        """Scene-serial schedule: each scene advances ``n_samples`` sample intervals.

        One task a scene. The CPU backend runs a top-level loop of fewer than about 1024
        iterations on one thread (``shared/design/platform.md``), so the loop runs over
        ``SCENE_PAD`` iterations a scene in blocks of that size, the first of each
        doing the scene's work: a batch then spreads over the thread pool. One scene runs
        serially (a parallel launch costs 0.1-0.5 ms on the CPU, see Engine.read).
        """
        ti.loop_config(block_dim=SCENE_PAD, serialize=self.layout.n_scenes == 1)
        for t in range(self.layout.n_scenes * SCENE_PAD):
            if t % SCENE_PAD == 0:
                s = t // SCENE_PAD
                self.advance_scene(s, n_samples, steps_per_sample[s])

    # -- the grain-parallel schedule: a launch a stage ------------------------------------
    def advance_grains(self, n_samples: int, steps_per_sample: np.ndarray) -> None:
        """Grain-parallel schedule: seven launches a step, each a parallel loop over
        (scene, grain) or (scene, cell), then one a sample. A scene with fewer steps
        than the longest sits out the rest of the sample; a failed scene stops."""
        steps = np.asarray(steps_per_sample, dtype=np.int32)
        self.set_sample_steps(steps)
        top = int(steps.max()) if steps.size else 0
        for k in range(n_samples):
            self.clear_step_stats()
            for m in range(top):
                self.stage_predict(m)
                self.stage_clear_cells()
                self.stage_bin()
                self.stage_list()
                self.stage_contacts()
                self.stage_correct()
                self.stage_finish()
            self.stage_sample(k)

    @ti.kernel
    def set_sample_steps(self, steps: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        for s in range(self.layout.n_scenes):
            self.sample_steps[s] = steps[s]

    @ti.kernel
    def clear_step_stats(self):
        for s, c in ti.ndrange(self.layout.n_scenes, N_STEP_STATS):
            self.step_stat[s, c] = 0.0

    @ti.kernel
    def stage_predict(self, m: ti.i32):
        """Which scenes take step m, then the predictor of their bodies."""
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            on = 0
            if self.fail[s, 0] == 0 and m < self.sample_steps[s]:
                on = 1
            if on == 1:
                dt = self.param[s, Engine.P_DT]
                self.predict_grain(s, i, dt)
                if i == 0:
                    self.predict_sleeper(s, dt)
                    for c in ti.static(range(N_STEP_STATS)):
                        self.step_stat[s, c] = 0.0
            if i == 0:
                self.step_on[s] = on

    @ti.kernel
    def stage_clear_cells(self):
        for s, cx, cy in ti.ndrange(self.layout.n_scenes, self.layout.cells_x,
                                    self.layout.cells_y):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.cell_count[s, cx, cy] = 0

    @ti.kernel
    def stage_bin(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.bin_grain(s, i)

    @ti.kernel
    def stage_list(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.list_neighbours(s, i)

    @ti.kernel
    def stage_contacts(self):
        """Every grain's owned contacts; the scene's sums of the step gathered with atomic
        adds (integer counts and maxima are exact; energy sums are order-dependent)."""
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1:
                if i == 0 and self.rebuild[s] != 0:  # the lists were rebuilt this step
                    self.rebuild[s] = 0
                    self.rebuilds[s] += 1
                dt = self.param[s, Engine.P_DT]
                z, zb, zp, dmi, evi, efi, eri = self.grain_contacts(s, i, dt,
                                                                     self.time[s] + dt)
                ti.atomic_add(self.step_stat[s, SS["contacts"]], z)
                ti.atomic_add(self.step_stat[s, SS["boundary_contacts"]], zb)
                ti.atomic_add(self.step_stat[s, SS["permanent"]], zp)
                ti.atomic_max(self.step_stat[s, SS["depth_max"]], dmi)
                if ti.static(self.layout.energy):
                    ti.atomic_add(self.step_stat[s, SS["dissipated_viscous"]], evi)
                    ti.atomic_add(self.step_stat[s, SS["dissipated_friction"]], efi)
                    ti.atomic_add(self.step_stat[s, SS["contact_residual"]], eri)
                if dmi > self.param[s, Engine.P_MAX_DEPTH]:
                    # a grain past the limit (the scene schedule names the deepest one)
                    self.set_fail_at(s, FAIL_OVERLAP, i, -1, dmi, self.steps[s] + 1)

    @ti.kernel
    def stage_correct(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1:
                self.correct_grain(s, i, self.param[s, Engine.P_DT])

    @ti.kernel
    def stage_finish(self):
        for s in range(self.layout.n_scenes):
            if self.step_on[s] == 1:
                dt = self.param[s, Engine.P_DT]
                self.finish_step(s, dt, self.time[s] + dt,
                                 self.step_stat[s, SS["dissipated_viscous"]],
                                 self.step_stat[s, SS["dissipated_friction"]],
                                 self.step_stat[s, SS["contact_residual"]])
                self.accumulate_step(s, dt, int(self.step_stat[s, SS["contacts"]]),
                                     int(self.step_stat[s, SS["permanent"]]))

    @ti.kernel
    def stage_sample(self, k: ti.i32):
        for s in range(self.layout.n_scenes):
            self.write_sample(s, k, int(self.step_stat[s, SS["contacts"]]),
                              int(self.step_stat[s, SS["boundary_contacts"]]),
                              int(self.step_stat[s, SS["permanent"]]),
                              self.step_stat[s, SS["depth_max"]])

    @ti.kernel
    def prepare(self):
        """Neighbour lists, rotations and accelerations consistent with the current state."""
        for s in range(self.layout.n_scenes):
            for i in range(self.layout.n_grains):
                self.rotate(s, i)
            self.build_neighbours(s)  # (the pair gaps need the rotations)

    @ti.kernel
    def elastic_energy(self, out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
        """Each scene's contact elastic energy (see :meth:`elastic`), J."""
        for s in range(self.layout.n_scenes):
            out[s] = self.elastic(s)

    @ti.kernel
    def copy_openings(self, s: ti.i32, n: ti.i32, t: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      point: ti.types.ndarray(ndim=2),
                      pair: ti.types.ndarray(dtype=ti.i32, ndim=2)):
        """The first ``n`` openings of scene s into (n,), (n, 2) and (n, 2) arrays: a
        frame's few events, not the buffers' whole capacity (MB a frame); a serial loop
        on the CPU (see Engine.read)."""
        ti.loop_config(serialize=self.serial_reads)
        for k in range(n):
            t[k] = self.event_time[s, k]
            p = self.event_point[s, k]
            point[k, 0] = p[0]
            point[k, 1] = p[1]
            q = self.event_pair[s, k]
            pair[k, 0] = q[0]
            pair[k, 1] = q[1]

    @ti.kernel
    def first_failed_scene(self) -> ti.i32:
        """The lowest index of a scene that has failed, or -1 (one launch, no copy)."""
        first = -1
        ti.loop_config(serialize=True)
        for s in range(self.layout.n_scenes):
            if first < 0 and self.fail[s, 0] != 0:
                first = s
        return first

    # ==================================================================================
    # host side
    # ==================================================================================
    #: version of the state's layout (field shapes): part of cache keys
    STATE_VERSION = 4
    #: fields that make up the state of a run (checkpoints)
    STATE_FIELDS = ("param", "grain_body", "grain_rot", "grain_mass", "grain_inertia",
                    "grain_radius", "grain_q", "grain_v", "grain_a", "grain_d3", "grain_d4",
                    "grain_d5", "grain_ref", "sleeper_q", "sleeper_v", "sleeper_a",
                    "sleeper_d3", "sleeper_d4", "sleeper_d5", "contact_other",
                    "contact_count", "contact_ut", "contact_work", "contact_age", "contact_point",
                    "contact_fn", "contact_ft", "contact_depth", "nbr", "nbr_count", "nbr_gap",
                    "rebuild", "rebuilds", "time", "steps", "acc", "energy_acc")

    def state_arrays(self) -> dict:
        """Every field of the run's state as numpy arrays (a checkpoint)."""
        return {name: getattr(self, name).to_numpy() for name in self.STATE_FIELDS}

    def restore_arrays(self, arrays: dict, partial: bool = False) -> list[str]:
        """Inverse of :meth:`state_arrays`; shapes must match this Engine's layout.

        ``partial``: fields missing from ``arrays`` or of another shape (a layout with other
        compile-time features: another integrator's derivatives, friction or energy
        history) keep their current values instead of raising; values are cast to this
        engine's precision. Returns the names of the fields left as they were.
        """
        kept = []
        for name in self.STATE_FIELDS:
            fld = getattr(self, name)
            current = fld.to_numpy()
            a = arrays.get(name) if partial else arrays[name]
            if a is None or tuple(a.shape) != tuple(current.shape):
                if partial:
                    kept.append(name)
                    continue
                raise ValueError(f"checkpoint field {name} has shape {a.shape}, "
                                 f"engine expects {current.shape}")
            fld.from_numpy(np.asarray(a).astype(current.dtype, copy=False))
        if "nbr_gap" in kept or "grain_ref" in kept:
            self.nbr_gap.fill(-1.0)  # no pair skipped until the next build
        return kept

    def read(self, name: str, s: int | None = None) -> np.ndarray:
        """Field ``name`` as a new numpy array, or scene ``s``'s part of it (the field's
        first axis is the scene). The same values as ``to_numpy()`` (``[s]``); on the CPU
        one serial copy (about 50 us, against 0.1-0.5 ms for ``to_numpy``'s parallel
        launch); on a GPU ``to_numpy``."""
        fld = getattr(self, name)
        n = fld.n if isinstance(fld, ti.MatrixField) else 0
        if not self.serial_reads or (n and fld.m != 1):
            a = fld.to_numpy()
            return a if s is None else a[s]
        dtype = to_numpy_type(fld.dtype)
        tail = (n,) if n else ()
        if s is None or len(fld.shape) == 1:
            out = np.empty(tuple(fld.shape) + tail, dtype=dtype)
            _read_field(fld, n, out)
            return out if s is None else out[s]
        if not 0 <= s < fld.shape[0]:
            raise IndexError(f"scene {s} of a batch of {fld.shape[0]}")
        out = np.empty(tuple(fld.shape[1:]) + tail, dtype=dtype)
        _read_scene(fld, n, s, out)
        return out

    def zero(self, name: str) -> None:
        """Set scalar field ``name`` to 0 (``fill(0)`` but a serial loop on the CPU)."""
        fld = getattr(self, name)
        if self.serial_reads and not isinstance(fld, ti.MatrixField):
            _zero_field(fld)
        else:
            fld.fill(0)

    def reset_accumulators(self, scenes=None):
        acc = self.read("acc")
        idx = slice(None) if scenes is None else scenes
        acc[idx] = 0.0
        acc[idx, AC["peak_abs_a"]] = 0.0
        acc[idx, AC["peak_a"]] = -np.inf
        acc[idx, AC["min_a"]] = np.inf
        self.acc.from_numpy(acc)


# -- host reads: one serial loop a field --------------------------------------------------
# ``Field.to_numpy`` runs a parallel loop, and a parallel launch of the CPU backend costs
# 0.1-0.5 ms whatever its size; a serial loop into a numpy array costs about 50 us
# (benchmarks/host_reads.py). A recorded run reads a dozen fields a frame.
@ti.kernel
def _read_field(field: ti.template(), n: ti.template(), out: ti.types.ndarray()):
    ti.loop_config(serialize=True)
    for I in ti.grouped(ti.ndrange(*field.shape)):
        if ti.static(n == 0):
            out[I] = field[I]
        else:
            v = field[I]
            for k in ti.static(range(n)):
                out[I, k] = v[k]


@ti.kernel
def _read_scene(field: ti.template(), n: ti.template(), s: ti.i32,
                out: ti.types.ndarray()):
    ti.loop_config(serialize=True)
    for I in ti.grouped(ti.ndrange(*field.shape[1:])):
        if ti.static(n == 0):
            out[I] = field[s, I]
        else:
            v = field[s, I]
            for k in ti.static(range(n)):
                out[I, k] = v[k]


@ti.kernel
def _zero_field(field: ti.template()):
    ti.loop_config(serialize=True)
    for I in ti.grouped(ti.ndrange(*field.shape)):
        field[I] = ti.cast(0, field.dtype)


def cell_grid(width: float, height: float, radius_max: float, skin: float,
              ) -> tuple[float, int, int]:
    """Cell size (m) and counts so that neighbours are within the 3 x 3 block."""
    cell = 2.0 * radius_max + skin
    return cell, max(1, math.ceil(width / cell) + 1), max(1, math.ceil(height / cell) + 1)
