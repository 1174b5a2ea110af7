"""The recording contract's names, defined once (``docs/recording.md``).

Entity paths, timelines, property names and the units and meanings of the scalar series
that a run writes. The recorder (:mod:`tigrain.io.recorder`), the run that feeds it
(:mod:`tigrain.run`) and the reader (:mod:`analysis.io`) all take them from here. Plain
constants: importing this module imports nothing else.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

#: Version of the recording schema; bumped on any change of the contract (2: the walls'
#: sizes are the components ``width`` and ``height`` of ``/world/walls``; 3: the file keeps
#: the exact data, the contacts of each frame at ``/contacts/pairs``, and the drawn layers
#: only with ``record.drawn = true``, the openings' points at ``/world/openings``).
SCHEMA_VERSION = 3
#: Schema versions the reader understands.
SUPPORTED_SCHEMA_VERSIONS: tuple[int, ...] = (1, 2, 3)

#: Application id shared by every run, so one stored blueprint lays out every recording.
APPLICATION_ID = "tigrain"
#: Component type given to list-valued scene entries, so a one-element list reads back as a list.
LIST_COMPONENT_TYPE = "tigrain.List"
#: Component listing scene keys whose value was ``None`` (Arrow cannot type a bare null).
NONE_KEYS_COMPONENT = "tigrain.none_keys"

# -- timelines ---------------------------------------------------------------------------
#: Duration timeline: seconds since the load started (set-up phases at negative times),
#: stored as integer nanoseconds.
TIMELINE_TIME = "time"
#: Sequence timeline: the load cycle ``n = 1, 2, ...``.
TIMELINE_CYCLE = "cycle"

# -- entities ----------------------------------------------------------------------------
PATH_SCENE = "/scene"
PATH_STATUS = "/run/status"
PATH_WORLD = "/world"
PATH_WALLS = "/world/walls"
PATH_GRAINS = "/world/grains"
PATH_SLEEPER = "/world/sleeper"
PATH_CONTACTS = "/world/contacts"
PATH_SHAPE = "/grains/shape"
PATH_POSE = "/grains/pose"
PATH_OPENINGS = "/contacts/openings"
#: The contacts of each frame (schema 3).
PATH_PAIRS = "/contacts/pairs"
#: The openings' drawn points (schema 3; before it, ``/contacts/openings`` held them).
PATH_OPENINGS_DRAWN = "/world/openings"
#: How a file of drawn layers only (``tigrain view RUN.rrd --drawn-to RUN.drawn.rrd``) is
#: named: a folder's recordings leave such files out.
DRAWN_SUFFIX = ".drawn.rrd"
PATH_LOG = "/log"
PATH_FIELDS = "/fields"
#: The parents of the contact-count series and of the per-cycle values.
PATH_CONTACT_SERIES = "/contacts"
PATH_CYCLES = "/cycles"
#: Entities whose data is float32 drawing only (the reader reads them on demand).
DRAWN_PATHS = (PATH_GRAINS, PATH_CONTACTS, PATH_OPENINGS_DRAWN)

#: Where Rerun keeps the recording's properties.
PROPERTIES_PATH = "/__properties"
PROPERTY_SCENE = "scene"
PROPERTY_VERSION = "tigrain_version"
PROPERTY_SCHEMA = "schema_version"
PROPERTY_STOP_REASON = "stop_reason"
PROPERTY_OK = "ok"
PROPERTY_PROVENANCE = "provenance"
#: Properties the recorder writes itself (``Recorder.set_property`` refuses them).
RESERVED_PROPERTIES = (PROPERTY_SCENE, PROPERTY_VERSION, PROPERTY_SCHEMA,
                       PROPERTY_STOP_REASON, PROPERTY_OK, PROPERTY_PROVENANCE)

#: Stop reason written when the interpreter exits with the recording still open.
EXIT_WITHOUT_CLOSE_REASON = "process exited without closing the recording"

#: Boundary ids in contact pairs are ``N + k`` (N = number of grains), in this order.
BOUNDARY_NAMES = ("floor", "side wall", "symmetry plane", "sleeper")

# -- scalar series -----------------------------------------------------------------------
#: Engine sample channel -> entity path on ``time``, while the load runs.
SAMPLE_PATHS: Mapping[str, str] = MappingProxyType({
    "settlement": "/sleeper/settlement",
    "force": "/sleeper/force",
    "sleeper_a": "/sleeper/acceleration",
    "sleeper_v": "/sleeper/velocity",
    "sleeper_y": "/sleeper/position",
    "contacts": "/contacts/count",
    "boundary_contacts": "/contacts/boundary_count",
    "permanent": "/contacts/permanent",
    "kinetic": "/energy/kinetic",
    "v_max": "/grains/max_speed",
    "depth_max": "/contacts/max_overlap",
})
#: Energy channel -> entity path on ``time`` (``record.energy = true``).
ENERGY_PATHS: Mapping[str, str] = MappingProxyType({
    "potential": "/energy/potential",
    "elastic": "/energy/elastic",
    "sleeper_kinetic": "/energy/sleeper_kinetic",
    "balance_error": "/energy/balance_error",
    "work_load": "/energy/work_load",
    "work_gravity_sleeper": "/energy/work_gravity_sleeper",
    "dissipated_viscous": "/energy/dissipated_viscous",
    "dissipated_friction": "/energy/dissipated_friction",
    "contact_residual": "/energy/contact_residual",
})
#: Set-up sample channel -> entity path on ``time`` (at negative times).
SETUP_PATHS: Mapping[str, str] = MappingProxyType({
    "kinetic": "/setup/kinetic",
    "v_max": "/setup/max_speed",
    "contacts": "/setup/contacts",
    "boundary_contacts": "/setup/boundary_contacts",
    "depth_max": "/setup/max_overlap",
})
#: Cycle value -> entity path on ``cycle``.
CYCLE_PATHS: Mapping[str, str] = MappingProxyType({
    "settlement": "/cycles/settlement",
    "permanent_contacts": "/cycles/permanent_contacts",
    "contacts": "/cycles/contacts",
    "peak_acceleration": "/cycles/peak_acceleration",
    "peak_up_acceleration": "/cycles/peak_up_acceleration",
    "peak_down_acceleration": "/cycles/peak_down_acceleration",
    "acceleration_amplitude": "/cycles/acceleration_amplitude",
})

#: Unit and meaning of every scalar entity a run writes (``"1"``: a count or a ratio).
ENTITY_DOCS: Mapping[str, tuple[str, str]] = MappingProxyType({
    "/sleeper/settlement": ("m", "h(t): downward sleeper displacement since the load started"),
    "/sleeper/force": ("N", "applied load F(t) of load.form (docs/model.md, \"The load\")"),
    "/sleeper/acceleration": ("m/s2", "sleeper acceleration, up positive"),
    "/sleeper/velocity": ("m/s", "sleeper velocity, up positive"),
    "/sleeper/position": ("m", "height of the sleeper's bottom face above the floor"),
    "/contacts/count": ("1", "active grain-grain contacts"),
    "/contacts/boundary_count": ("1", "active grain-boundary contacts"),
    "/contacts/permanent": ("1", "grain-grain contacts older than the age threshold"),
    "/contacts/max_overlap": ("m", "deepest contact overlap"),
    "/grains/max_speed": ("m/s", "speed of the fastest grain"),
    "/energy/kinetic": ("J", "kinetic energy of the grains"),
    "/energy/potential": ("J", "gravitational energy of the grains"),
    "/energy/elastic": ("J", "work stored in the contacts' springs"),
    "/energy/sleeper_kinetic": ("J", "kinetic energy of the sleeper"),
    "/energy/balance_error": ("J", "energy balance error (tigrain.engine.energy)"),
    "/energy/work_load": ("J", "work of the load on the sleeper"),
    "/energy/work_gravity_sleeper": ("J", "work of gravity on the sleeper"),
    "/energy/dissipated_viscous": ("J", "energy dissipated by the dashpots"),
    "/energy/dissipated_friction": ("J", "energy dissipated by sliding"),
    "/energy/contact_residual": ("J", "what a contact's spring still held when it opened"),
    "/setup/kinetic": ("J", "kinetic energy of the grains during the set-up"),
    "/setup/max_speed": ("m/s", "speed of the fastest grain during the set-up"),
    "/setup/contacts": ("1", "grain-grain contacts during the set-up"),
    "/setup/boundary_contacts": ("1", "grain-boundary contacts during the set-up"),
    "/setup/max_overlap": ("m", "deepest contact overlap during the set-up"),
    "/cycles/settlement": ("m", "h(n): settlement averaged over cycle n"),
    "/cycles/permanent_contacts": ("1", "z(n): permanent contacts averaged over cycle n"),
    "/cycles/contacts": ("1", "grain-grain contacts averaged over cycle n"),
    "/cycles/peak_acceleration": ("g", "peak |a| of the sleeper in cycle n, in g"),
    "/cycles/peak_up_acceleration": ("g", "peak upward acceleration of the sleeper in cycle n, in g"),
    "/cycles/peak_down_acceleration": ("g", "peak downward acceleration of the sleeper in cycle n, in g"),
    "/cycles/acceleration_amplitude": ("g", "amplitude of the sleeper's acceleration at the load "
                                            "frequency in cycle n, in g"),
})


def unit_of(path: str) -> str:
    """The unit of a scalar entity of :data:`ENTITY_DOCS` ("" for another path)."""
    return ENTITY_DOCS.get(path, ("", ""))[0]
