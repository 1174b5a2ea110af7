"""The recording layer: what a run writes to its Rerun ``.rrd`` file and how.

``schema`` is the recording contract's names (entity paths, timelines, units, properties,
boundary names): plain constants that the reader in ``analysis.io`` imports too. ``values``
encodes scene values and properties as typed Arrow arrays; ``rrd`` writes the file from
Rerun's encoded bytes; ``style`` holds the colours and the viewer's blueprint; ``viewer``
reaches a live viewer; ``stop`` closes recordings on termination signals; ``recorder`` is
the :class:`~tigrain.io.recorder.Recorder` that a run logs into; ``fields`` is the
coordination and solid-fraction maps (numpy only); ``provenance`` says what made a run.
Importing this package imports nothing heavy; ``recorder``, ``values``, ``rrd``, ``style``
and ``viewer`` import rerun.
"""
