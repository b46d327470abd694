"""The pure core: algorithms and protocol state machines.

Nothing here performs I/O, reads a clock or sleeps; every function that depends on
time takes ``now`` (seconds, the caller's monotonic clock).
"""
