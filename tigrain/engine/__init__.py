"""The engine: Taichi fields with a leading scene axis and the kernels that advance them.

``layout`` (the compile-time :class:`Layout`, the run-time parameter table, channel and
failure names: Taichi-free), ``fields`` (the Model, State and Buffers groups),
``bodies``, ``neighbours``, ``contacts``, ``motion``, ``step``, ``schedules`` (the physics,
one concept a module, composed into the :class:`~tigrain.engine.engine.Engine`),
``energy`` (the energy balance from the recorded channels).

Importing this package does not import Taichi; ``Engine`` is imported on first use.
"""

from .layout import *  # noqa: F401,F403  (Taichi-free names)
from .layout import __all__ as _layout_names

__all__ = [*_layout_names, "Engine"]


def __getattr__(name):
    if name == "Engine":
        from .engine import Engine

        return Engine
    raise AttributeError(f"module 'tigrain.engine' has no attribute {name!r}")
