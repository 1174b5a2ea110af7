"""Scene configuration: frozen dataclasses loaded from TOML, validated before any kernel runs.

A scene file (docs/scene-keys.md) has the sections ``[grains]``, ``[container]``,
``[contact]``, ``[sleeper]``, ``[load]``, ``[solver]``, ``[protocol]``, ``[record]``, plus
the top-level ``name`` and ``seed``. Every key is SI unless its name says otherwise.

Fields are marked ``compile=True`` when they are baked into the kernels (changing them
builds a new :class:`~tigrain.engine.Engine`); all others are run-time values held in
Taichi fields, so a batch of scenes may differ in them without recompiling.

Validation messages name the key, the value and what is allowed
(:class:`~tigrain.errors.SceneError`). ``--set key=value`` overrides go through the same
checks as the file (:func:`load_scene`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .errors import SceneError

G = 9.81  # m/s2, gravity used throughout


def _f(default, *, compile: bool = False, doc: str = "", check=None):
    """A dataclass field with the metadata used by the validator and the docs."""
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default),
                     metadata={"compile": compile, "doc": doc, "check": check})
    return field(default=default, metadata={"compile": compile, "doc": doc, "check": check})


# -- checks: each returns None when fine or the sentence of what is allowed ---------------

def positive(v):
    return None if v > 0 else "must be > 0"


def non_negative(v):
    return None if v >= 0 else "must be >= 0"


def fraction_open(v):
    return None if 0 < v <= 1 else "must be in (0, 1]"


def one_of(*options):
    def check(v):
        return None if v in options else f"must be one of {', '.join(map(repr, options))}"
    return check


def in_range(lo, hi):
    def check(v):
        return None if lo <= v <= hi else f"must be in [{lo}, {hi}]"
    return check


def in_half_open(lo, hi):
    def check(v):
        return None if lo <= v < hi else f"must be in [{lo}, {hi})"
    return check


@dataclass(frozen=True)
class Grains:
    count: int = _f(175, compile=True, doc="number of grains", check=positive)
    r_min: float = _f(0.005, doc="smallest r1, m", check=positive)
    r_max: float = _f(0.005, doc="largest r1, m", check=positive)
    r2_ratio: tuple = _f((0.25, 0.75), doc="bounds of r2 / r1, each in (0, 1]")
    density: float = _f(2710.0, doc="grain density, kg/m3 (diorite)", check=positive)
    shape: str = _f("ellipse_hexagon", doc="shape builder (tigrain.physics.shapes.SHAPES)")
    vertices: int = _f(6, compile=True, doc="vertices per grain (compile-time bound)",
                       check=in_range(3, 16))


@dataclass(frozen=True)
class Container:
    width: float = _f(0.075, doc="R: distance from the symmetry plane to the side wall, m",
                      check=positive)
    height: float = _f(0.6, doc="height of the domain, m; a grain above it is an error",
                       check=positive)
    thickness: float = _f(1.0, doc="out-of-plane thickness t, m (docs/calibration.md)",
                          check=positive)


@dataclass(frozen=True)
class Contact:
    E: float = _f(46.9e9, doc="Young modulus, Pa", check=positive)
    nu: float = _f(0.25, doc="Poisson ratio", check=in_half_open(0, 0.5))
    mu: float = _f(0.8, doc="grain-grain friction coefficient", check=non_negative)
    mu_wall: float = _f(0.8, doc="friction on floor, side wall and sleeper",
                        check=non_negative)
    c_n: float = _f(1000.0, doc="normal calibration constant: k_n = E t / (c_n (1 - nu^2))",
                    check=positive)
    c_t: float = _f(1000.0, doc="tangential calibration constant", check=positive)
    alpha_n: float = _f(0.8, doc="normal damping, fraction of critical", check=non_negative)
    alpha_t: float = _f(0.1, doc="tangential damping, fraction of critical",
                        check=non_negative)
    sliding: str = _f("paper", compile=True,
                      doc="'paper': F_t = sign(F_t^e) mu F_n - gamma_t v_t when sliding "
                          "(eqa4); 'capped': |F_t| <= mu F_n including damping",
                      check=one_of("paper", "capped"))
    force_point: str = _f("centroid", compile=True,
                          doc="where the contact force acts: 'middle' of the contact segment "
                              "(the paper's o) or 'centroid' of the overlap area",
                          check=one_of("middle", "centroid"))
    friction: str = _f("auto", compile=True,
                       doc="'auto': tangential history only if some mu > 0; 'on'; 'off'",
                       check=one_of("auto", "on", "off"))
    symmetry_dashpot: bool = _f(True, compile=True,
                                doc="true: the symmetry plane takes the law with mu = 0, whose "
                                    "sliding branch keeps -gamma_t v_t under contact.sliding = "
                                    "'paper'; false: it carries no tangential force at all "
                                    "(static loads then fall more often into the self-excited "
                                    "cycle of docs/model.md, \"The symmetry plane\")")


@dataclass(frozen=True)
class Sleeper:
    enabled: bool = _f(True, compile=True, doc="place a sleeper on the bed")
    width_fraction: float = _f(0.5, doc="sleeper width / R: 0.5 partially, 1 fully confined",
                               check=fraction_open)
    mass: float = _f(6.0, doc="sleeper mass m_s, kg: a steel slab of the partially confined "
                              "sleeper's size (docs/calibration.md)", check=positive)
    height: float = _f(0.02, doc="sleeper thickness (drawing and contact box), m",
                       check=positive)
    drop_height: float = _f(0.0, doc="gap between the bed top and the sleeper at placement, m",
                            check=non_negative)


@dataclass(frozen=True)
class Load:
    F0: float = _f(500.0, doc="static force, N", check=non_negative)
    dF: float = _f(1500.0, doc="force amplitude, N: the sine's amplitude, the haversine's "
                               "swing from F0 to its peak F0 + dF", check=non_negative)
    form: str = _f("haversine",
                   doc="the cyclic load F(t): 'sine' F0 + dF sin(wt) as printed (pulls the "
                       "sleeper up when dF > F0); 'haversine' F0 + dF (1 - cos(wt)) / 2 "
                       "(starts at F0, peaks at F0 + dF, never below F0); 'clipped' "
                       "max(0, F0 + dF sin(wt)). A reading of the paper: docs/model.md",
                   check=one_of("sine", "haversine", "clipped"))
    frequency: float = _f(30.0, doc="loading frequency, Hz", check=positive)
    cycles: int = _f(1000, doc="number of load cycles", check=non_negative)


@dataclass(frozen=True)
class Solver:
    dt: float = _f(2.0e-6, doc="time step, s (reduced so a sample holds whole steps)",
                   check=positive)
    integrator: str = _f("verlet", compile=True,
                         doc="'verlet' (velocity Verlet) or 'gear' (predictor-corrector)",
                         check=one_of("gear", "verlet"))
    gear_values: int = _f(5, compile=True, doc="stored Taylor values of the Gear scheme (4-6)",
                          check=in_range(4, 6))
    precision: str = _f("f64", compile=True, doc="'f64' or 'f32'", check=one_of("f64", "f32"))
    arch: str = _f("cpu", compile=True, doc="'cpu' or 'cuda'", check=one_of("cpu", "cuda"))
    schedule: str = _f("auto", compile=True,
                       doc="'scene' (one thread a scene, many steps a launch: small scenes "
                           "on a CPU), 'grain' (parallel over grains, a launch a stage: "
                           "large scenes, GPUs) or 'auto' (grain on cuda, else scene)",
                       check=one_of("auto", "scene", "grain"))
    skin: float = _f(0.2, doc="neighbour-list skin, fraction of r_max", check=positive)
    contacts_per_grain: int = _f(16, compile=True, doc="contact slots per grain",
                                 check=in_range(4, 64))
    neighbours_per_grain: int = _f(24, compile=True, doc="neighbour-list slots per grain",
                                   check=in_range(4, 128))
    max_overlap: float = _f(0.1, doc="overlap / r_min that stops the run as unstable",
                            check=positive)
    # The critical step is one contact's; a grain with several contacts vibrates faster.
    # 0.2 x critical is 4.26e-6 s for the presets: a paired study of 20 beds found the loaded
    # bed's first cycle off the converged run by 0.38-0.48 % of its motion at 1e-6 to
    # 4e-6 s and by 4.8 % at 5e-6 s (0.23 x critical): docs/performance.md, "Speed
    # against error"; the energy balance: docs/model.md, "Time step".
    dt_safety: float = _f(0.2, doc="fraction of the critical step allowed",
                          check=fraction_open)


@dataclass(frozen=True)
class Protocol:
    fill_gap: float = _f(0.1, doc="gap between generated grains, fraction of r_max",
                         check=non_negative)
    v_rms: float = _f(2e-3, doc="equilibrium criterion: root-mean-square grain speed "
                                "sqrt(2 E_kin / M), m/s", check=positive)
    v_max: float = _f(0.05, doc="equilibrium criterion: largest grain speed, m/s (a few "
                                "isolated grains keep oscillating in place, docs/model.md)",
                      check=positive)
    hold: float = _f(0.005, doc="time the criterion must hold, s", check=non_negative)
    max_time: float = _f(2.0, doc="deposition gives up after this simulated time, s",
                         check=positive)
    static_max_time: float = _f(2.0, doc="static-load phase limit, s", check=positive)
    sample_interval: float = _f(5e-4, doc="equilibrium check interval, s", check=positive)
    settle_damping: float = _f(0.0, doc="local damping of a deposition or static load "
                                        "still moving after protocol.damping_after (Cundall's: "
                                        "each grain's unbalanced force loses this fraction "
                                        "against its velocity; the sleeper and the loading are "
                                        "not damped): 0 = off, e.g. 0.7 for beds whose set-up "
                                        "keeps oscillating (docs/model.md); whether it is > 0 is "
                                        "compile-time",
                               check=in_half_open(0, 1))
    damping_after: float = _f(1.0, doc="simulated time into a set-up phase after which "
                                       "protocol.settle_damping comes on, s (a phase done "
                                       "earlier is not damped at all)", check=non_negative)


@dataclass(frozen=True)
class Record:
    samples_per_cycle: int = _f(100, doc="scalar samples per load cycle; the loading's time "
                                "step is solver.dt shortened so that a sample holds a whole "
                                "number of steps", check=positive)
    frames_per_cycle: int = _f(10, doc="geometry frames per load cycle", check=positive)
    permanent_age: str = _f("1 period",
                            doc="age threshold of permanent contacts: 'K period(s)' or seconds")
    deposition_frames: int = _f(40, doc="geometry frames over deposition and static load",
                                check=non_negative)
    energy: bool = _f(False, compile=True, doc="energy bookkeeping (costs a little)")
    openings: bool = _f(True, compile=True, doc="record every contact opening")
    openings_capacity: int = _f(200000, compile=True, doc="opening events per sample buffer",
                                check=positive)
    drawn: bool = _f(False, doc="also write the drawn layers (outlines, contact network, "
                                "sleeper box, openings' points: float32 copies of the exact "
                                "data, about half the file) into the recording, so that a "
                                "plain `rerun FILE` shows the grains; `tigrain view` draws "
                                "them for a file without them, a live viewer always gets them")
    fields: bool = _f(True, doc="coordination and solid-fraction maps (/fields), averaged "
                                "over the loading frames from cycle record.fields_start")
    fields_start: int = _f(1, doc="first load cycle whose frames enter the maps",
                           check=positive)
    checkpoint_cycles: int = _f(10, doc="save the run's state beside its recording every this "
                                        "many load cycles (OUT.ckpt.npz; `tigrain run --resume "
                                        "OUT.rrd` continues from the last one); 0 = never",
                                check=non_negative)


@dataclass(frozen=True)
class Scene:
    name: str = "scene"
    seed: int = 1
    grains: Grains = field(default_factory=Grains)
    container: Container = field(default_factory=Container)
    contact: Contact = field(default_factory=Contact)
    sleeper: Sleeper = field(default_factory=Sleeper)
    load: Load = field(default_factory=Load)
    solver: Solver = field(default_factory=Solver)
    protocol: Protocol = field(default_factory=Protocol)
    record: Record = field(default_factory=Record)

    # -- derived quantities (SI) -------------------------------------------------------
    @property
    def k_n(self) -> float:
        """Normal stiffness, N/m: E t / (c_n (1 - nu^2)) (paper, after eqa4)."""
        c = self.contact
        return c.E * self.container.thickness / (c.c_n * (1.0 - c.nu**2))

    @property
    def k_t(self) -> float:
        """Tangential stiffness, N/m."""
        c = self.contact
        return c.E * self.container.thickness / (c.c_t * (1.0 - c.nu**2))

    @property
    def period(self) -> float:
        return 1.0 / self.load.frequency

    @property
    def friction_on(self) -> bool:
        c = self.contact
        if c.friction == "auto":
            return c.mu > 0 or c.mu_wall > 0
        return c.friction == "on"

    @property
    def permanent_age_s(self) -> float:
        return parse_age(self.record.permanent_age, self.period)

    @property
    def sleeper_width(self) -> float:
        return self.sleeper.width_fraction * self.container.width

    def replace(self, **sections) -> "Scene":
        return dataclasses.replace(self, **sections)


SECTIONS = {f.name: f.type for f in fields(Scene) if f.name not in ("name", "seed")}
SECTION_TYPES = {"grains": Grains, "container": Container, "contact": Contact,
                 "sleeper": Sleeper, "load": Load, "solver": Solver, "protocol": Protocol,
                 "record": Record}


def parse_age(text: str, period: float) -> float:
    """'2 periods' -> 2 T; '0.01' -> 0.01 s. Raises SceneError on anything else."""
    s = str(text).strip().lower()
    for unit in ("periods", "period"):
        if s.endswith(unit):
            num = s[: -len(unit)].strip() or "1"
            try:
                value = float(num) * period
            except ValueError:
                break
            if value > 0:
                return value
            break
    else:
        try:
            value = float(s.removesuffix("s").strip())
            if value > 0:
                return value
        except ValueError:
            pass
    raise SceneError("record.permanent_age", text, "must be '<K> period(s)' or a time in s, > 0")


# -- loading --------------------------------------------------------------------------

def _coerce(key: str, value: Any, default: Any) -> Any:
    """Type-check one value against its default's type; int is accepted for float."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SceneError(key, value, "must be true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(key, value, "must be an integer")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(key, value, "must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(key, value, "must be finite")
        return value
    if isinstance(default, str):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and key.endswith(
                "permanent_age"):
            return str(value)
        if not isinstance(value, str):
            raise SceneError(key, value, "must be a string")
        return value
    if isinstance(default, tuple):
        if (not isinstance(value, (list, tuple)) or len(value) != len(default)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in value)):
            raise SceneError(key, value, f"must be a list of {len(default)} numbers")
        return tuple(float(v) for v in value)
    raise SceneError(key, value, "unsupported type")  # pragma: no cover


def _build_section(name: str, cls, data: Any):
    if not isinstance(data, dict):
        raise SceneError(name, data, "must be a table ([" + name + "])")
    allowed = {f.name: f for f in fields(cls)}
    values = {}
    for key, value in data.items():
        full = f"{name}.{key}"
        if key not in allowed:
            raise SceneError(full, value, "unknown key; allowed: " + ", ".join(allowed))
        f = allowed[key]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        value = _coerce(full, value, default)
        check = f.metadata.get("check")
        if check is not None:
            msg = check(value)
            if msg:
                raise SceneError(full, value, msg)
        values[key] = value
    return cls(**values)


def scene_from_dict(data: dict) -> Scene:
    """Build and validate a Scene from a nested dict (the parsed TOML)."""
    if not isinstance(data, dict):
        raise SceneError("<scene>", data, "must be a TOML table")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key == "name":
            if not isinstance(value, str) or not value or any(c in value for c in "/\\\0"):
                raise SceneError("name", value, "must be a non-empty string without slashes")
            kwargs["name"] = value
        elif key == "seed":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise SceneError("seed", value, "must be an integer >= 0")
            kwargs["seed"] = value
        elif key in SECTION_TYPES:
            kwargs[key] = _build_section(key, SECTION_TYPES[key], value)
        else:
            raise SceneError(key, value, "unknown key; allowed: name, seed, "
                             + ", ".join(SECTION_TYPES))
    scene = Scene(**kwargs)
    validate(scene)
    return scene


def parse_override(text: str) -> tuple[str, Any]:
    """'load.dF=1000' -> ('load.dF', 1000). Values are TOML; bare words become strings."""
    if "=" not in text:
        raise SceneError(text, None, "an override is written key=value, e.g. load.dF=1000",
                         message=f"override '{text}' has no '=': write it key=value, e.g. "
                                 f"{text.strip() or 'load.dF'}=1000")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_overrides(data: dict, overrides: list[str] | dict) -> dict:
    """Return a deep copy of ``data`` with dotted-key overrides applied."""
    import copy

    out = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, dict) else map(parse_override, overrides)
    for key, value in items:
        parts = key.split(".")
        if len(parts) == 1:
            if parts[0] not in ("name", "seed"):
                raise SceneError(key, value, "unknown key; top-level keys are name and seed, "
                                 "others are section.key (e.g. load.dF)")
            out[parts[0]] = value
            continue
        if len(parts) != 2 or parts[0] not in SECTION_TYPES:
            raise SceneError(key, value, "unknown key; sections: " + ", ".join(SECTION_TYPES))
        out.setdefault(parts[0], {})[parts[1]] = value
    return out


def load_scene(path: str | Path | None = None, overrides: list[str] | dict | None = None,
               ) -> Scene:
    """Load a scene file (or the defaults when ``path`` is None) and apply overrides."""
    data: dict = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise SceneError("<file>", str(path), "scene file not found",
                             message=f"scene file '{path}' not found")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise SceneError("<file>", str(path), f"is not valid TOML: {exc}",
                             message=f"scene file '{path}' is not valid TOML: {exc}") from None
        except UnicodeDecodeError:
            raise SceneError("<file>", str(path), "is not a UTF-8 text file",
                             message=f"scene file '{path}' is not a UTF-8 text file") from None
        data.setdefault("name", path.stem)
    if overrides:
        data = apply_overrides(data, overrides)
    return scene_from_dict(data)


# -- cross-field validation --------------------------------------------------------------

def critical_time_step(scene: Scene) -> float:
    """Critical step of the stiffest, lightest contact, s.

    The lightest grain (r1 = r_min, r2 = r2_ratio[0] r1, a thin hexagon) against a wall
    with the larger of k_n and k_t: the effective mass of a contact at a vertex is
    ``1 / (1/m + r1^2 / I)``. For a damped oscillator integrated by central differences
    the limit is ``2 / w (sqrt(1 + z^2) - z)``, w = sqrt(k / m_eff), z the damping ratio.
    """
    from .physics.shapes import polygon_properties, ellipse_hexagon

    g = scene.grains
    r1 = g.r_min
    verts = ellipse_hexagon(r1, g.r2_ratio[0] * r1, 0.0, g.vertices)
    area, _, polar = polygon_properties(verts)
    m = g.density * area * scene.container.thickness
    inertia = g.density * polar * scene.container.thickness
    m_eff = 1.0 / (1.0 / m + r1**2 / inertia)
    k = max(scene.k_n, scene.k_t)
    w = math.sqrt(k / m_eff)
    # gamma = alpha sqrt(m k) on the grain mass: damping ratio alpha/2 sqrt(m_eff/m) <= alpha/2
    z = max(scene.contact.alpha_n, scene.contact.alpha_t) / 2.0 * math.sqrt(m_eff / m)
    return 2.0 / w * (math.sqrt(1.0 + z * z) - z)


def _most_extreme(values: dict[str, float]) -> str:
    """The key whose value lies furthest from 1 in magnitude (by its decimal exponent)."""
    return max(values, key=lambda k: abs(math.log10(abs(values[k]))) if values[k] else math.inf)


def _critical_step_in_range(scene: Scene) -> float:
    """:func:`critical_time_step`, once the quantities it is computed from are checked:
    the grain masses and moments of inertia, the stiffnesses and the contact's squared
    frequency must be positive, finite, normal numbers (not subnormal, where precision is
    lost). Each key's own range check admits values (a density of 1e-308 kg/m3, a
    stiffness constant of 1e-300) whose products under- or overflow; a quantity that
    leaves the range raises SceneError naming the key furthest from 1 among its factors.
    So does a critical step that does (from the quotients of quantities in range)."""
    from .physics.shapes import ellipse_hexagon, polygon_properties

    g, c, t = scene.grains, scene.contact, scene.container.thickness

    def check(quantity: float, factors: dict[str, float], what: str) -> float:
        if not (math.isfinite(quantity) and quantity >= sys.float_info.min):
            key = _most_extreme(factors)
            raise SceneError(key, factors[key], f"gives {what} = {quantity!r}, outside the "
                             "range of double-precision numbers (from "
                             + ", ".join(f"{k} = {v!r}" for k, v in factors.items())
                             + "): must keep it positive, finite and above "
                             f"{sys.float_info.min!r}")
        return quantity

    mass_keys = {"grains.density": g.density, "container.thickness": t}
    masses = []  # the lightest grain's and the heaviest's
    for r1, ratio in ((g.r_min, g.r2_ratio[0]), (g.r_max, g.r2_ratio[1])):
        area, _, polar = polygon_properties(ellipse_hexagon(r1, ratio * r1, 0.0, g.vertices))
        masses.append(check(g.density * area * t, mass_keys, "a grain mass (kg)"))
        check(g.density * polar * t, mass_keys, "a grain's moment of inertia (kg m2)")
    for k, c_key in ((scene.k_n, "contact.c_n"), (scene.k_t, "contact.c_t")):
        check(k, {"contact.E": c.E, "container.thickness": t,
                  c_key: getattr(c, c_key.split(".")[1])},
              f"a contact stiffness (N/m, {'k_n' if c_key.endswith('n') else 'k_t'})")
    check(max(scene.k_n, scene.k_t) / masses[0],
          {"contact.E": c.E, "grains.density": g.density},
          "the squared contact frequency k / m (1/s2)")
    return check(critical_time_step(scene), {"contact.E": c.E, "grains.density": g.density,
                                             "container.thickness": t},
                 "the critical time step of the stiffest contact (s)")


def validate(scene: Scene) -> None:
    """Checks that involve several keys; raises SceneError naming the first key at fault."""
    g, c, s = scene.grains, scene.container, scene.sleeper
    if g.r_min > g.r_max:
        raise SceneError("grains.r_min", g.r_min, f"must be <= grains.r_max = {g.r_max}")
    if g.r_min < 1e-6:
        raise SceneError("grains.r_min", g.r_min, "must be >= 1e-6 m (grains below a micron "
                         "are outside the model's range)")
    lo, hi = g.r2_ratio
    if not (0 < lo <= 1 and 0 < hi <= 1):
        raise SceneError("grains.r2_ratio", list(g.r2_ratio), "each bound must be in (0, 1]")
    if lo > hi:
        raise SceneError("grains.r2_ratio", list(g.r2_ratio), "lower bound must be <= upper")
    from .physics.shapes import SHAPES

    if g.shape not in SHAPES:
        raise SceneError("grains.shape", g.shape, "must be one of " + ", ".join(SHAPES))
    if c.width < 4 * g.r_max:
        raise SceneError("container.width", c.width,
                         f"too narrow for grains of r_max = {g.r_max}: must be >= 4 r_max "
                         f"= {4 * g.r_max}")
    if c.height < 8 * g.r_max:
        raise SceneError("container.height", c.height, f"must be >= 8 r_max = {8 * g.r_max}")
    if s.width_fraction > 1.0:
        raise SceneError("sleeper.width_fraction", s.width_fraction,
                         "a sleeper wider than the container is not allowed: must be <= 1")
    scene.permanent_age_s  # parses or raises
    if scene.record.frames_per_cycle > scene.record.samples_per_cycle:
        raise SceneError("record.frames_per_cycle", scene.record.frames_per_cycle,
                         f"must be <= record.samples_per_cycle = {scene.record.samples_per_cycle}")
    if scene.record.samples_per_cycle % scene.record.frames_per_cycle:
        raise SceneError("record.frames_per_cycle", scene.record.frames_per_cycle,
                         "must divide record.samples_per_cycle "
                         f"({scene.record.samples_per_cycle})")
    pr = scene.protocol
    if pr.settle_damping > 0 and pr.damping_after >= max(pr.max_time, pr.static_max_time):
        raise SceneError("protocol.damping_after", pr.damping_after,
                         "must be below protocol.max_time and static_max_time "
                         f"({pr.max_time}, {pr.static_max_time} s) for "
                         "protocol.settle_damping to act")
    dt_crit = _critical_step_in_range(scene)
    limit = scene.solver.dt_safety * dt_crit
    if scene.solver.dt > limit:
        raise SceneError("solver.dt", scene.solver.dt,
                         f"above the stability limit of the stiffest pair: must be <= "
                         f"{limit:.3g} s (dt_safety {scene.solver.dt_safety} x critical "
                         f"{dt_crit:.3g} s for k = {max(scene.k_n, scene.k_t):.3g} N/m)")


# -- resolved form ----------------------------------------------------------------------

def scene_to_dict(scene: Scene) -> dict:
    """Nested plain dict of every resolved value (lists for tuples)."""
    out: dict[str, Any] = {"name": scene.name, "seed": scene.seed}
    for name in SECTION_TYPES:
        section = getattr(scene, name)
        out[name] = {f.name: (list(v) if isinstance(v := getattr(section, f.name), tuple) else v)
                     for f in fields(section)}
    return out


def scene_to_flat(scene: Scene) -> dict:
    """Flat {'section.key': value} view, as stored in recordings."""
    nested = scene_to_dict(scene)
    flat = {"name": nested.pop("name"), "seed": nested.pop("seed")}
    for section, values in nested.items():
        for key, value in values.items():
            flat[f"{section}.{key}"] = value
    return flat


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def scene_to_toml(scene: Scene) -> str:
    """The resolved scene as TOML text; ``load_scene`` reads it back to an equal Scene."""
    nested = scene_to_dict(scene)
    lines = [f"name = {_toml_value(nested.pop('name'))}", f"seed = {nested.pop('seed')}"]
    for section, values in nested.items():
        lines.append(f"\n[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


_KEY_REFERENCE_INTRO = """
Every key a scene file (or `--set key=value`) may set, from the scene's own
definitions (`tigrain/scene.py`; regenerate this file with `python -m tigrain.scene >
docs/scene-keys.md`). Compile-time keys are baked into the kernels: scenes of one batch
(a sweep's `--batch`, an ensemble) must agree on them; every other key is a run-time value.
Top level: `name` (a non-empty string without slashes, used in output names) and `seed`
(an integer >= 0; every random draw derives from it).
"""


def key_reference() -> str:
    """Every scene key as a Markdown table (``docs/scene-keys.md``): its default, what
    values are allowed (the validator's own sentence), whether it is compile-time, and
    its meaning. ``python -m tigrain.scene`` prints it."""
    lines = ["# Scene keys", "", *_KEY_REFERENCE_INTRO.strip().splitlines(), ""]
    for section, cls in SECTION_TYPES.items():
        lines += [f"## `[{section}]`", "", "| key | default | allowed | compile-time | meaning |",
                  "| --- | --- | --- | --- | --- |"]
        for f in fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            check = f.metadata.get("check")
            allowed = ""
            if check is not None:  # every check refuses NaN, with its sentence of the allowed
                allowed = (check(float("nan")) or "").removeprefix("must be ")
            compiled = "yes" if f.metadata.get("compile") else ""
            doc = f.metadata.get("doc", "").replace("|", "\\|")
            lines.append(f"| `{f.name}` | `{_toml_value(default)}` | {allowed} | {compiled} "
                         f"| {doc} |")
        lines.append("")
    return "\n".join(lines)


def compile_key(scene: Scene) -> tuple:
    """The compile-time part of a scene: scenes with equal keys share one Engine."""
    key = []
    for name in SECTION_TYPES:
        section = getattr(scene, name)
        key += [(name, f.name, getattr(section, f.name)) for f in fields(section)
                if f.metadata.get("compile")]
    key.append(("derived", "friction_on", scene.friction_on))
    key.append(("derived", "settle_damping_on", scene.protocol.settle_damping > 0))
    return tuple(key)


if __name__ == "__main__":
    print(key_reference(), end="")
