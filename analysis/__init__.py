"""Taichi-free analysis of tigrain recordings (numpy/scipy only).

Submodules are imported on first attribute access, so ``import analysis`` stays cheap and
``analysis.io.load_run`` works without an explicit ``import analysis.io``.
"""

from __future__ import annotations

import importlib

__all__ = ["io", "cycles", "settlement", "transition", "rls", "causality", "summary", "table",
           "fields", "figures", "notebook"]


def __getattr__(name: str):
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
