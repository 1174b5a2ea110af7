"""The Engine: Taichi fields with a leading scene axis and the kernels that advance them.

One ``Engine`` per process and layout (each ``ti.data_oriented`` instance compiles its
own kernels): its :class:`~tigrain.engine.layout.Layout` holds every compile-time choice
(sizes, integrator, which features exist); every physical parameter (stiffness, friction,
damping, load, frequency, time step, geometry) is a run-time value in a per-scene row of
``param``, so a batch of scenes that differ in them shares one compilation.

The Engine is its fields (``tigrain.engine.fields``: the :class:`Model`, :class:`State`
and :class:`Buffers` groups, each field also an attribute of the Engine, where the kernels
address it) and the physics composed from one part a concept: ``bodies`` (outlines and
kinematics), ``neighbours``, ``contacts``, ``motion`` (integration and the load), ``step``
(a step and its measurements) and ``schedules`` (the scene-serial and grain-parallel
drivers). Here: the host side (reads, writes, checkpoints of the state).

Bodies and ids: grains ``0..N-1``; boundaries ``N + FLOOR`` (y = 0), ``N + WALL``
(x = R), ``N + SYMMETRY`` (x = 0, frictionless), ``N + SLEEPER``. A contact is owned by
its lower id (the grain), which keeps its tangential spring and age from step to step.
"""

import numpy as np
import taichi as ti
from taichi.lang.util import to_numpy_type

from .. import runtime
from .bodies import Bodies
from .contacts import Contacts
from .fields import STATE_FIELDS, STATE_VERSION, Buffers, Model, State, place_scene_structs
from .layout import AC, SCENE_PARAMS, Layout, PARAM
from .motion import Motion
from .neighbours import Neighbours
from .schedules import Schedules
from .step import Step

__all__ = ["Engine"]


@ti.data_oriented
class Engine(Bodies, Neighbours, Contacts, Motion, Step, Schedules):
    """Fields and kernels for ``layout.n_scenes`` independent scenes of equal grain count."""

    def __init__(self, layout: Layout):
        self.layout = L = layout
        # host reads by serial copies (Engine.read) on the CPU backends
        self.serial_reads = runtime.arch_in_use() in ("x64", "arm64")
        f = float  # the default real type chosen at ti.init (f64 or f32)
        self.model = Model(L, f)
        self.state = State(L, f)
        self.buffers = Buffers(L, f)
        place_scene_structs(L.n_scenes, self.state, self.buffers)
        for group in (self.model, self.state, self.buffers):  # the kernels' names for them
            for name, fld in vars(group).items():
                setattr(self, name, fld)

    # ==================================================================================
    # host side
    # ==================================================================================
    #: version of the state's layout (tigrain.engine.fields)
    STATE_VERSION = STATE_VERSION
    #: fields that make up the state of a run (checkpoints): tigrain.engine.fields
    STATE_FIELDS = STATE_FIELDS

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



# ``Engine.P_<NAME>``: the parameter indices of ``tigrain.engine.layout.PARAM`` for host code
for _name, _unit, _meaning in SCENE_PARAMS:
    setattr(Engine, f"P_{_name}", getattr(PARAM, _name))
del _name, _unit, _meaning
