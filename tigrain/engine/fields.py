"""The engine's Taichi fields, in three groups: what the model fixes, what a run's state
is, and the buffers a step works in.

Every per-scene field leads with the scene axis ``S``; ``N`` grains, ``V`` vertices, ``K``
contact slots and ``NB`` neighbour slots a grain (``Layout``). Units are SI; ``f`` is the
real type chosen at ``ti.init`` (f64 by default). A field of a feature the layout leaves
out (Gear derivatives under Verlet, friction or energy history) is a (1, ...) placeholder.

* :class:`Model`: per-scene data fixed through a run: the run-time parameter rows and the
  grains' shapes and masses.
* :class:`State`: what the physics advances from step to step: poses and their
  derivatives, the sleeper, the clock, each contact's history.
* :class:`Buffers`: what a step derives from the state and keeps to the next one (the
  rotated outlines, neighbour lists, the contacts' last forces), the cycle accumulators,
  and the scratch of a step (forces, cells, samples, openings, failure flags).

A checkpoint stores the model, the state and the buffers named in
:data:`Buffers.STORED`: with them a resumed run continues to the bit
(:data:`STATE_FIELDS`). The per-scene scalars of the state and the buffers are placed
together as one padded struct a scene (:func:`place_scene_structs`): scene-major arrays of
them would put neighbouring scenes in one cache line, and the threads of a batch would
fight over it every step.
"""

from __future__ import annotations

import taichi as ti

from .layout import ACC_STRIDE, ENERGY_ACC, N_PARAMS, N_STEP_STATS, SAMPLE_CHANNELS, Layout

__all__ = ["Model", "State", "Buffers", "STATE_FIELDS", "STATE_VERSION", "place_scene_structs"]


class Model:
    """What a run fixes per scene."""

    #: every field of this group (all are stored in a checkpoint)
    NAMES = ("param", "grain_body", "grain_mass", "grain_inertia", "grain_radius")

    def __init__(self, L: Layout, f):
        S, N, V = L.n_scenes, L.n_grains, L.n_vertices
        #: (S, N_PARAMS): run-time parameters, one row a scene (``layout.SCENE_PARAMS``)
        self.param = ti.field(f, shape=(S, N_PARAMS))
        #: (S, N, V) vec2: body-frame vertices about the centroid, CCW, m
        self.grain_body = ti.Vector.field(2, f, shape=(S, N, V))
        #: (S, N): grain mass, kg
        self.grain_mass = ti.field(f, shape=(S, N))
        #: (S, N): moment of inertia about the centroid, kg m2
        self.grain_inertia = ti.field(f, shape=(S, N))
        #: (S, N): circumradius about the centroid, m
        self.grain_radius = ti.field(f, shape=(S, N))


class State:
    """What the physics advances from step to step."""

    NAMES = ("grain_q", "grain_v", "grain_a", "grain_d3", "grain_d4", "grain_d5",
             "sleeper_q", "sleeper_v", "sleeper_a", "sleeper_d3", "sleeper_d4", "sleeper_d5",
             "time", "steps", "contact_other", "contact_count", "contact_ut", "contact_work",
             "contact_age")

    def __init__(self, L: Layout, f):
        S, N, K = L.n_scenes, L.n_grains, L.contacts_per_grain
        gear = L.integrator == "gear"
        hd = (S, N) if gear else (1, 1)
        #: (S, N) vec3: pose q = (x, y, angle), m and rad
        self.grain_q = ti.Vector.field(3, f, shape=(S, N))
        #: (S, N) vec3: its velocity, m/s and rad/s
        self.grain_v = ti.Vector.field(3, f, shape=(S, N))
        #: (S, N) vec3: its acceleration, m/s2 and rad/s2
        self.grain_a = ti.Vector.field(3, f, shape=(S, N))
        #: (S, N) vec3: the Gear scheme's third to fifth derivatives (unscaled)
        self.grain_d3 = ti.Vector.field(3, f, shape=hd)
        self.grain_d4 = ti.Vector.field(3, f, shape=hd if L.gear_values >= 5 else (1, 1))
        self.grain_d5 = ti.Vector.field(3, f, shape=hd if L.gear_values >= 6 else (1, 1))
        # -- per-scene scalars (placed by place_scene_structs): the sleeper's vertical
        # coordinate and derivatives in component 1 of a vec3, m, m/s, m/s2, ...
        self.sleeper_q = ti.Vector.field(3, f)
        self.sleeper_v = ti.Vector.field(3, f)
        self.sleeper_a = ti.Vector.field(3, f)
        self.sleeper_d3 = ti.Vector.field(3, f)
        self.sleeper_d4 = ti.Vector.field(3, f)
        self.sleeper_d5 = ti.Vector.field(3, f)
        #: (S,): the scene's clock, s (always f64: the phase of the load)
        self.time = ti.field(ti.f64)
        #: (S,): steps taken
        self.steps = ti.field(ti.i64)
        # -- contacts owned by grain i (the lower id), slot k ------------------------------
        #: (S, N, K): the other body's id (grains 0..N-1, boundaries N + k), -1 empty
        self.contact_other = ti.field(ti.i32, shape=(S, N, K))
        #: (S, N): contacts owned by the grain
        self.contact_count = ti.field(ti.i32, shape=(S, N))
        #: (S, N, K): tangential spring elongation u_t, m (friction layouts)
        self.contact_ut = ti.field(f, shape=(S, N, K) if L.friction else (1, 1, 1))
        #: (S, N, K): work stored in the normal spring since the contact formed, J (energy)
        self.contact_work = ti.field(f, shape=(S, N, K) if L.energy else (1, 1, 1))
        #: (S, N, K): time since the contact formed, s
        self.contact_age = ti.field(f, shape=(S, N, K))


class Buffers:
    """What a step derives and keeps, the accumulators, and a step's scratch."""

    #: the buffers a checkpoint stores: derived from the state, but computed at another
    #: time than a resumed run would recompute them (neighbour lists at their last build,
    #: the contacts' forces of the last step), and the cycle accumulators
    STORED = ("grain_rot", "grain_ref", "contact_point", "contact_fn", "contact_ft",
              "contact_depth", "nbr", "nbr_count", "nbr_gap", "rebuild", "rebuilds", "acc",
              "energy_acc")

    def __init__(self, L: Layout, f):
        S, N, V, K, NB = (L.n_scenes, L.n_grains, L.n_vertices, L.contacts_per_grain,
                          L.neighbours_per_grain)
        #: (S, N, V) vec2: the outline rotated to the grain's angle, about its centroid, m
        self.grain_rot = ti.Vector.field(2, f, shape=(S, N, V))
        #: (S, N) vec3: fx, fy (N) and torque (N m) of the step
        self.grain_force = ti.Vector.field(3, f, shape=(S, N))
        #: (S, N) vec3: (x, y, angle) at the last neighbour build
        self.grain_ref = ti.Vector.field(3, f, shape=(S, N))
        #: (S, N): bound on any vertex's displacement since the neighbour build, m
        self.grain_move = ti.field(f, shape=(S, N))
        # -- per-scene scalars (placed by place_scene_structs) -----------------------------
        self.sleeper_force = ti.field(f)  # contact force from grains, up, N
        self.rebuild = ti.field(ti.i32)  # the neighbour lists are built again next step
        self.rebuilds = ti.field(ti.i64)  # builds so far
        self.fail_step = ti.field(ti.i64)  # the step of the first failure
        self.fail_value = ti.field(f)  # the value that failed (an overlap, m)
        self.event_count = ti.field(ti.i32)  # openings in the event buffers
        self.acc = ti.field(ti.f64)  # (S, ACC_STRIDE): ACC_CHANNELS, then padding
        self.energy_acc = ti.field(ti.f64)  # (S, len(ENERGY_ACC)), J
        self.fail = ti.field(ti.i32)  # (S, 3): failure code, grain, other body
        self.fail_claim = ti.field(ti.i32)  # grain schedule: threads that tried to fail s
        self.sample_steps = ti.field(ti.i32)  # grain schedule: steps of the current sample
        self.step_on = ti.field(ti.i32)  # grain schedule: scene s takes the current step
        self.step_stat = ti.field(f)  # (S, len(STEP_STATS)): the current step's sums
        self._pad = ti.Vector.field(8, ti.f64)  # a cache line between two scenes' structs
        # -- the contacts' last step (S, N, K) ------------------------------------------
        self.contact_point = ti.Vector.field(2, f, shape=(S, N, K))  # world, m
        self.contact_fn = ti.field(f, shape=(S, N, K))  # normal force, N
        self.contact_ft = ti.field(f, shape=(S, N, K))  # tangential force, N
        self.contact_depth = ti.field(f, shape=(S, N, K))  # overlap u_n, m
        # -- neighbour lists and the cell grid ---------------------------------------------
        self.nbr = ti.field(ti.i32, shape=(S, N, NB))  # (S, N, NB): neighbour ids
        self.nbr_count = ti.field(ti.i32, shape=(S, N))
        #: (S, N, NB): a pair's separation at the build, less a margin (< 0: touching), m
        self.nbr_gap = ti.field(f, shape=(S, N, NB))
        self.cell_count = ti.field(ti.i32, shape=(S, L.cells_x, L.cells_y))
        self.cell_item = ti.field(ti.i32, shape=(S, L.cells_x, L.cells_y, L.cell_capacity))
        # -- measurements ----------------------------------------------------------------
        #: (S, sample_capacity, len(SAMPLE_CHANNELS)): the samples of a frame interval
        self.sample_buf = ti.field(ti.f64, shape=(S, L.sample_capacity, len(SAMPLE_CHANNELS)))
        E = L.openings_capacity if L.openings else 1
        self.event_time = ti.field(ti.f64, shape=(S, E))  # opening times, s
        self.event_point = ti.Vector.field(2, f, shape=(S, E))  # where, m
        self.event_pair = ti.Vector.field(2, ti.i32, shape=(S, E))  # the two bodies' ids


#: Every field a checkpoint stores.
STATE_FIELDS = Model.NAMES + State.NAMES + Buffers.STORED
#: Version of the stored state's layout (field shapes): part of cache keys (4: the pair gaps).
STATE_VERSION = 4


def place_scene_structs(S: int, state: State, buffers: Buffers) -> None:
    """Place the per-scene scalars of ``state`` and ``buffers`` as one padded struct a
    scene (the accumulator and statistics rows inside it)."""
    scene = ti.root.dense(ti.i, S)
    scene.place(state.time, state.steps, state.sleeper_q, state.sleeper_v, state.sleeper_a,
                state.sleeper_d3, state.sleeper_d4, state.sleeper_d5, buffers.sleeper_force,
                buffers.rebuild, buffers.rebuilds, buffers.fail_step, buffers.fail_value,
                buffers.event_count, buffers.fail_claim, buffers.sample_steps, buffers.step_on)
    scene.dense(ti.j, ACC_STRIDE).place(buffers.acc)
    scene.dense(ti.j, N_STEP_STATS).place(buffers.step_stat)
    scene.dense(ti.j, len(ENERGY_ACC)).place(buffers.energy_acc)
    scene.dense(ti.j, 3).place(buffers.fail)
    scene.place(buffers._pad)
