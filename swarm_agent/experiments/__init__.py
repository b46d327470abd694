"""Experiments on the simulator: one scenario flown by full agents (``runner``), injected
faults, the calibration legs and parameter sweeps (``sweep``)."""
