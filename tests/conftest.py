"""Shared helpers of the physics tests: thread setting, rectangles, and the scenes whose
compiled layouts (one Engine each per process) the test files share."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from tigrain.physics.shapes import pad_vertices  # noqa: E402


def rectangle(width: float, height: float, n_vertices: int = 6) -> np.ndarray:
    """CCW rectangle centred on the origin, padded with collinear vertices to n_vertices."""
    w, h = 0.5 * width, 0.5 * height
    return pad_vertices(np.array([[-w, -h], [w, -h], [w, h], [-w, h]]), n_vertices)


#: Compile-time settings shared by the small-scene physics tests (one Engine per layout and
#: process: every test that builds its scene from these reuses the same compiled kernels).
TWO_GRAINS = ("grains.count=2", "sleeper.enabled=false", "record.openings=false",
              "contact.friction=on")


def two_grain_scene(*overrides: str, integrator: str = "gear", sliding: str = "paper"):
    """A two-grain scene without sleeper; run-time values from ``overrides``."""
    from tigrain.scene import load_scene

    return load_scene(None, [*TWO_GRAINS, f"solver.integrator={integrator}",
                             f"contact.sliding={sliding}", *overrides])


#: Compile-time settings of the 60-grain bed tests (deposition, neighbours, batch).
BED = ("grains.count=60", "sleeper.enabled=false", "record.openings=false")


def bed_scene(*overrides: str):
    """A 60-grain scene of default 5 mm grains without sleeper."""
    from tigrain.scene import load_scene

    return load_scene(None, [*BED, *overrides])
