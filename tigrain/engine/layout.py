"""The engine's compile-time layout and the names of what its fields hold.

Taichi-free: the checkpoint store and the host read these names without starting Taichi.
A :class:`Layout` holds every compile-time choice of an engine (sizes, integrator, which
features exist); every physical parameter is a run-time value in one row of
``Engine.param`` a scene, named by :data:`SCENE_PARAMS`.

Bodies and ids: grains ``0..N-1``; boundaries ``N + FLOOR`` (y = 0), ``N + WALL``
(x = R), ``N + SYMMETRY`` (x = 0, frictionless), ``N + SLEEPER``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..io.schema import BOUNDARY_NAMES

__all__ = ["Layout", "cell_grid", "SCENE_PARAMS", "N_PARAMS", "PARAM", "LOAD_FORMS", "FLOOR", "WALL",
           "SYMMETRY", "SLEEPER", "BOUNDARY_NAMES", "FAILURES", "SAMPLE_CHANNELS", "CH",
           "ENERGY_ACC", "EA", "ACC_CHANNELS", "AC", "ACC_STRIDE", "SCENE_PAD", "STEP_STATS",
           "SS", "N_STEP_STATS"]

#: Boundary ids, in :data:`~tigrain.io.schema.BOUNDARY_NAMES`' order.
FLOOR, WALL, SYMMETRY, SLEEPER = range(len(BOUNDARY_NAMES))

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

#: One scene's run-time parameters, in the order of a row of ``Engine.param``: (name,
#: unit, meaning). ``PARAM.<NAME>`` (and ``Engine.P_<NAME>``) is the index of each; the host
#: writes a row from the scene (``Simulation.write_params``) and the kernels read it.
SCENE_PARAMS = (
    ("DT", "s", "time step"),
    ("KN", "N/m", "normal stiffness k_n = E t / (c_n (1 - nu^2))"),
    ("KT", "N/m", "tangential stiffness k_t"),
    ("MU", "1", "grain-grain friction coefficient"),
    ("MU_WALL", "1", "friction on the floor, the side wall and the sleeper"),
    ("ALPHA_N", "1", "normal damping, fraction of critical"),
    ("ALPHA_T", "1", "tangential damping, fraction of critical"),
    ("GX", "m/s2", "gravity, x"),
    ("GY", "m/s2", "gravity, y"),
    ("WIDTH", "m", "container half-width R (the side wall's x)"),
    ("HEIGHT", "m", "container height (a grain above it is an error)"),
    ("F0", "N", "static load"),
    ("DF", "N", "load amplitude (load.form)"),
    ("OMEGA", "rad/s", "load circular frequency 2 pi f"),
    ("LOAD_ON", "flag", "the cyclic load acts (else F0 while the sleeper is on)"),
    ("SLEEPER_ON", "flag", "the sleeper is on the bed"),
    ("SLEEPER_MASS", "kg", "sleeper mass m_s"),
    ("SLEEPER_XL", "m", "sleeper's left edge (beyond the symmetry plane)"),
    ("SLEEPER_XR", "m", "sleeper's right edge"),
    ("SLEEPER_H", "m", "sleeper thickness"),
    ("SKIN", "m", "neighbour-list skin"),
    ("CELL", "m", "neighbour-grid cell size"),
    ("MAX_DEPTH", "m", "overlap that stops the run as unstable"),
    ("PERM_AGE", "s", "age of a permanent contact"),
    ("EVENTS_ON", "flag", "contact openings are recorded"),
    ("DAMP", "1", "set-up local damping (0: off)"),
    ("LOAD_FORM", "code", "the load's form (LOAD_FORMS)"),
)
#: Length of a scene's row of run-time parameters.
N_PARAMS = len(SCENE_PARAMS)


class PARAM:
    """The index of each run-time parameter in a row of ``Engine.param``: ``PARAM.DT``,
    ``PARAM.KN``, ... one attribute a name of :data:`SCENE_PARAMS` (set below)."""


for _k, (_name, _unit, _meaning) in enumerate(SCENE_PARAMS):
    setattr(PARAM, _name, _k)
del _k, _name, _unit, _meaning
#: ``load.form`` -> its code in the row's ``PARAM.LOAD_FORM`` (0 is the printed sine: a checkpoint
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


def cell_grid(width: float, height: float, radius_max: float, skin: float,
              ) -> tuple[float, int, int]:
    """Cell size (m) and counts so that neighbours are within the 3 x 3 block."""
    cell = 2.0 * radius_max + skin
    return cell, max(1, math.ceil(width / cell) + 1), max(1, math.ceil(height / cell) + 1)
