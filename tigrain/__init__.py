"""tigrain: discrete-element simulation of vibrated granular layers under a sleeper.

Importing the package is cheap: Taichi is initialised only by ``tigrain.runtime``.
"""

from __future__ import annotations

__version__ = "0.2.0"

from .io.schema import SCHEMA_VERSION  # noqa: E402  (the recording contract's version)

__all__ = ["__version__", "SCHEMA_VERSION"]
