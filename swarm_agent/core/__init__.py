"""The pure core: algorithms and protocol state machines.

Nothing here performs I/O, reads a clock or sleeps; every function that depends on
time takes ``now`` (seconds, the caller's monotonic clock). May import numpy,
pymap3d and the standard library only — never ``swarm_agent.runtime``, radios or
vehicles.
"""
