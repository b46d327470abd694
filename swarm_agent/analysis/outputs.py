"""The outputs of one run, as SPEC §10 fixes them — ``metrics.json``, ``trajectory.csv``
and the figures — written the same way by ``swarm-agent sim`` and ``swarm-agent sitl``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarm_agent.analysis.metrics import write_metrics
from swarm_agent.analysis.trajectory import Trajectory, write_csv
from swarm_agent.config.scenario import Scenario


def write_run_outputs(
    out_dir: Path,
    trajectory: Trajectory,
    metrics: dict[str, Any],
    scenario: Scenario,
    *,
    figures: bool,
    replay: bool = False,
) -> None:
    """metrics.json, trajectory.csv and (optionally) the figures and the animated
    ``replay.html`` into ``out_dir``. Sweeps never ask for the replay."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(out_dir / "trajectory.csv", trajectory)
    write_metrics(out_dir / "metrics.json", metrics)
    goals = {u.id: [tuple(g) for g in u.goals] for u in scenario.uavs}
    params = scenario.params_for(scenario.uavs[0])
    if figures:
        from swarm_agent.analysis.figures import render_run

        render_run(out_dir, trajectory, metrics, params, goals=goals)
    if replay:
        from swarm_agent.analysis.replay import write_replay

        write_replay(out_dir / "replay.html", trajectory, metrics, params, goals)
