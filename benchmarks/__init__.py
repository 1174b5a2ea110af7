"""Calibration, accuracy and speed studies, run from the repository root as
``python -m benchmarks.NAME --help`` (the shell scripts as ``bash benchmarks/NAME.sh``).

The maintained tools:

- ``paired``: two checkouts (or one with other environment variables) timed side by side.
- ``same_bits``: a checkout's scene-serial results, stored and compared to the bit.
- ``same_recording``: whether two recordings of one scene hold the same physics, to the bit.
- ``drawn_layers``: whether a recording's drawn layers, made afterwards, are those drawn live.
- ``lammps_reference``: LAMMPS's polygon style on the bench's bed, timed beside tigrain.
- ``ensemble``: convergence in the time step (or another setting) over a seed ensemble.
- ``calibration``: sleeper accelerations, overlaps and cost over the paper's load range.
- ``stability``: the time-step limit of a loaded bed (energy balance and overlaps against dt).
- ``gpu.sh``: the grain-parallel schedule on a CUDA machine, beside one CPU core.

Every other module is a probe kept because a page of ``docs/`` cites its numbers; its
docstring names the section ("Its numbers: ...").
"""
