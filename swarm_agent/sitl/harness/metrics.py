"""A SITL run's ``metrics.json`` figures from its processes and logs: those of
``swarm-agent sim`` and the SITL ones (CPU per process, exit codes, the autopilots' own faults)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarm_agent.sitl.harness.processes import Child
from swarm_agent.sitl.harness.slots import UavSlot


def flight_metrics(
    traj: Any, slots: Sequence[UavSlot], *, scenario: str, seed: int
) -> dict[str, Any]:
    """``swarm_agent.analysis.metrics`` of the trajectory, with the mission times (and
    whether each UAV reached its last goal) from the agents' logs."""
    from swarm_agent.analysis.metrics import UavOutcome, compute_metrics
    from swarm_agent.analysis.metrics import UavSpec as MetricsSpec

    outcomes = []
    for s in slots:
        a = s.agent_track
        reached = a.reached_goals >= len(s.spec.goals)
        outcomes.append(UavOutcome(s.id, reached, a.mission_time_s if reached else None))
    specs = [MetricsSpec.from_params(s.id, int(s.spec.flock), s.params) for s in slots]
    return compute_metrics(traj, specs, outcomes, scenario=scenario, seed=seed)


def cpu_figures(slots: Sequence[UavSlot]) -> dict[str, dict[str, float | None]]:
    """``agent_cpu_s``, ``agent_cpu_pct``, ``autopilot_cpu_s`` and ``autopilot_cpu_pct`` per
    UAV (from ``wait4``; the percentage over the process's life)."""
    return {
        "agent_cpu_s": {str(s.id): _round(s.agent.cpu_s if s.agent else None) for s in slots},
        "agent_cpu_pct": {str(s.id): _cpu_pct(s.agent) for s in slots},
        "autopilot_cpu_s": {
            str(s.id): _round(s.autopilot.cpu_s if s.autopilot else None) for s in slots
        },
        "autopilot_cpu_pct": {str(s.id): _cpu_pct(s.autopilot) for s in slots},
    }


def exit_codes(slots: Sequence[UavSlot]) -> dict[str, dict[str, int | None]]:
    """Per UAV, the exit codes of its agent and its autopilot (None: not started)."""
    return {
        str(s.id): {
            "agent": s.agent.returncode if s.agent else None,
            "autopilot": s.autopilot.returncode if s.autopilot else None,
        }
        for s in slots
    }


def autopilot_faults_per_uav(
    autopilot: str,
    slots: Sequence[UavSlot],
    out_dir: Path,
    rel: Callable[[float | None], float | None],
) -> dict[str, list[dict[str, Any]]]:
    """Per UAV, what its autopilot said of its own failures (PX4: STATUSTEXTs and
    console warnings; see ``sitl.px4.autopilot_faults``) — so that a PX4 instance
    that lost its sensors does not pass for an agent's failure."""
    if autopilot != "px4":
        return {}
    from swarm_agent.sitl.px4 import autopilot_faults

    out: dict[str, list[dict[str, Any]]] = {}
    for s in slots:
        console = out_dir / "logs" / f"autopilot{s.id}.out"
        try:
            lines = console.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            lines = []
        faults = autopilot_faults(s.truth.texts, lines)
        if faults:
            out[str(s.id)] = [{**f, "t_s": rel(f["t_s"])} for f in faults]
    return out


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


def _cpu_pct(child: Child | None) -> float | None:
    if child is None or child.cpu_s is None or child.exit_s is None:
        return None
    life = child.exit_s - child.started_s
    return round(100.0 * child.cpu_s / life, 2) if life > 0 else None
