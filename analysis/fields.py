"""Coordination-number and solid-fraction maps of a bed: :mod:`tigrain.io.fields`.

One logic for both ends: a run accumulates the maps while it goes (``/fields/...`` in its
recording) and :func:`analysis.figures.grain_maps` computes them from a recording's frames
when the run did not. The code lives with the recording (numpy only); this module is its
name in the analysis API.
"""

from tigrain.io.fields import MapGrid, default_cell, points_in_convex

__all__ = ["MapGrid", "default_cell", "points_in_convex"]
