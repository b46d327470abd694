"""Parameter sweeps: many scenario runs in a process pool, with a resumable run log.

Grid file (TOML). Paths are relative to the grid file::

    name = "chapter5"
    repeat = 30                  # optional default for --repeat
    seed_base = 0                # optional default for --seed-base

    [[setup]]                    # one setup = one scenario file (+ overrides)
    scenario = "../ca2/ca2_v2_r10.toml"
    name = "ca2_v2_r10"          # optional; default: the scenario file's stem
    group = "ca2"                # optional; default: the scenario file's directory name
    overrides = { max_speed_mps = 2.0 }   # optional, see below

    [[setup]]                    # several files at once (glob patterns allowed);
    scenarios = ["../ca3/*.toml"]   # each becomes a setup named by its stem

    [[product]]                  # one setup per combination of the `vary` values
    scenario = "../ca2/ca2_v2_r10.toml"
    name = "ca2_v{max_speed_mps:g}_r{reaction_distance_m:g}"   # str.format template
    group = "ca2"
    vary = { max_speed_mps = [1, 2, 3], reaction_distance_m = [5, 10, 15] }
    overrides = { comm_period_s = 1.0 }   # optional, applied to every combination

    [[group]]                    # optional: how a group's summary figures look
    name = "ca2"
    title = "Collision avoidance with 2 UAVs"
    x = "max_speed_mps"          # a behaviour key, or "setup" (one category per setup)
    series = "reaction_distance_m"   # a behaviour key or "" (no series)

Overrides: a plain key (a behaviour key such as ``max_speed_mps``, or ``planner``, so
``vary = { planner = ["force-torque", "orca", "potential-field"] }`` compares the
planners on one scenario: scenarios/grids/baselines.toml) is set in the
scenario's ``[defaults]`` and in every ``[[uav]]`` table that sets it, so the whole
setup flies with that value; ``name`` and ``duration_limit_s`` are top-level keys; a
dotted key (``world.packet_loss``) is a path into the scenario. A setup with
overrides runs a derived scenario file written to ``OUT/scenarios/<setup>.toml``. In a
``name`` template the fields are the varied keys' last path components and ``stem``.

Without a ``[[group]]`` table a group is drawn against ``max_speed_mps`` when its
setups differ in speed (else one category per setup), in series of whichever of
``flock_range_m`` (groups with flocks) or ``reaction_distance_m`` varies.

Runs: every setup is flown with seeds ``seed_base … seed_base + repeat − 1`` (the
same seeds for every setup). Each finished run appends one row to ``OUT/runs.csv``
(``RUN_COLUMNS``) with one ``write`` of a whole line; a sweep started again on the
same ``OUT`` skips the (setup, seed) pairs already there, retries runs that failed
and drops a torn last line. ``OUT/sweep.json`` records the setups and groups;
``OUT/summary.csv``, ``OUT/summary.json`` and the ``OUT/fig_*.png`` summary figures
are rebuilt from ``runs.csv`` at the end (and by ``swarm-agent report``).

Summary per setup (mean and 95 % Student-t CI over runs): mission time (per run the
mean over its UAVs, only runs where every UAV reached its goal), minimum distance
(all, other, flock), flock offset mean and std (per run the mean over its flocks),
the share of runs with safety violations and of unfinished runs, and per UAV its
mission time and minimum distance. For crowds (issue 11) also: pairs under the safety
distance per run (``safety_pairs_per_run``; flock members under the minimum flock
distance: ``flock_pairs_per_run``) and their maximum over runs, the closest approach
over all runs (``closest_m``, ``closest_other_m``), the share of runs in which every UAV
reached its goal (``all_reached_share``), the mission time against the ideal
``d/v + v/a`` (``time_ratio``: per run the mean over the UAVs that arrived;
``time_ratio_max``: the worst UAV of any run), and the shared radio channel's busy share
and the share of frame copies lost to collisions. ``airborne_*``: the same pair counts
and closest approaches over every instant both UAVs are in the air (take-off, hovering
and landing included: ``metrics.json`` ``airborne``), the figures safety claims use.
"""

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
