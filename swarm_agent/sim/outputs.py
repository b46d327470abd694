"""The outputs of one run, as SPEC §10 fixes them — ``metrics.json``, ``trajectory.csv``
and the figures — written the same way by ``swarm-agent sim`` and ``swarm-agent sitl``.
May import ``swarm_agent.sim`` (metrics, trajectory, figures) and ``swarm_agent.config``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarm_agent.config.scenario import Scenario
from swarm_agent.sim.metrics import write_metrics
from swarm_agent.sim.trajectory import Trajectory, write_csv


def write_run_outputs(
    out_dir: Path,
    trajectory: Trajectory,
    metrics: dict[str, Any],
    scenario: Scenario,
    *,
    figures: bool,
) -> None:
    """metrics.json, trajectory.csv and (optionally) the figures into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(out_dir / "trajectory.csv", trajectory)
    write_metrics(out_dir / "metrics.json", metrics)
    if figures:
        from swarm_agent.sim.figures import render_run

        goals = {u.id: [tuple(g) for g in u.goals] for u in scenario.uavs}
        render_run(out_dir, trajectory, metrics, scenario.params_for(scenario.uavs[0]), goals=goals)
