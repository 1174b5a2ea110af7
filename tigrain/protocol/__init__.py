"""The protocol of a run: the phases, what they tell observers, and where states are kept.

``simulation`` (:class:`~tigrain.protocol.simulation.Simulation`: generation,
deposition, static load, cyclic loading of a batch of scenes on one engine),
``observers`` (the snapshots and measurements it hands out), ``checkpoint`` (the one
store of a state: resume, shared set-ups, the bench's beds) and ``setups`` (set-ups
shared by the runs of one bed).
"""
