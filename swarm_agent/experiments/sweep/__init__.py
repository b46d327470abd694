"""Parameter sweeps: many scenario runs in a process pool, with a resumable run log.

More in docs/modules.md."""

from swarm_agent.experiments.sweep.grid import (
    Grid,
    GridError,
    GroupStyle,
    Setup,
    default_group_style,
    load_grid,
    toml_dumps,
)
from swarm_agent.experiments.sweep.pool import SweepResult, run_sweep
from swarm_agent.experiments.sweep.report import summarise, write_report
from swarm_agent.experiments.sweep.runlog import (
    RUN_COLUMNS,
    Runner,
    default_runner,
    metrics_to_row,
    read_runs,
)

__all__ = [
    "RUN_COLUMNS",
    "Grid",
    "GridError",
    "GroupStyle",
    "Runner",
    "Setup",
    "SweepResult",
    "default_group_style",
    "default_runner",
    "load_grid",
    "metrics_to_row",
    "read_runs",
    "run_sweep",
    "summarise",
    "toml_dumps",
    "write_report",
]
