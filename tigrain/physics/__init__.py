"""The physics leaves: pure functions of the model, each with a numpy twin in ``tests/``.

``geometry`` (polygon overlap, crossing points, the contact frame), ``contact_law`` (the
paper's spring-dashpot law with Coulomb sliding, ``eqa4``), ``integrators`` (Gear
predictor-corrector and velocity Verlet), as Taichi functions; ``shapes`` (grain outlines
with exact mass properties) and ``packing`` (seeded loose packings), in numpy. Nothing
here holds state or imports another layer of the package.
"""
