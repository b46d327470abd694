"""Calibration: one UAV alone, flown by the full agent, against the ideal mission times.

More in docs/modules.md."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_agent.config import load_scenario_text
from swarm_agent.experiments.runner import simulate
from swarm_agent.sim.vloop import run_virtual

__all__ = [
    "IDEAL_ACCEL_MPS2",
    "LEGS",
    "SPEEDS",
    "LegResult",
    "fly_all",
    "fly_lone_leg",
    "ideal_time_s",
    "markdown_table",
]

#: The acceleration of the dissertation's ideal mission times (SPEC §8, §9).
IDEAL_ACCEL_MPS2 = 2.29
#: The legs of the chapter-5 scenarios: ca2 (40 m), ca3 (20 m, through the centre of a
#: 10 m circle), ca4 (28.28 m, the diagonal of a 20 m square), as (name, north, east).
LEGS: tuple[tuple[str, float, float], ...] = (
    ("40 m", 40.0, 0.0),
    ("20 m", -10.0, 17.320508075688775),
    ("28.28 m", 20.0, 20.0),
)
SPEEDS: tuple[float, ...] = (1.0, 2.0, 3.0)


@dataclass(frozen=True, slots=True)
class LegResult:
    """One lone leg flown by the agent."""

    leg: str
    distance_m: float
    max_speed_mps: float
    ideal_s: float
    mission_time_s: float
    """The mission clock: START to entering the goal tolerance (SPEC §7)."""
    cruise_mps: float
    """The highest horizontal speed while FLYING (the cruise plateau of a trapezoid)."""
    path_length_m: float

    @property
    def time_error(self) -> float:
        """mission_time / ideal − 1."""
        return self.mission_time_s / self.ideal_s - 1.0

    @property
    def cruise_error(self) -> float:
        """cruise / max speed − 1."""
        return self.cruise_mps / self.max_speed_mps - 1.0


def ideal_time_s(distance_m: float, speed_mps: float) -> float:
    """``d/v + v/a`` (the dissertation's ideal mission time)."""
    return distance_m / speed_mps + speed_mps / IDEAL_ACCEL_MPS2


def _scenario_text(north: float, east: float, speed: float) -> str:
    return f"""name = "calibration"
duration_limit_s = {math.ceil(3.0 * ideal_time_s(math.hypot(north, east), speed)) + 60}

[defaults]
max_speed_mps = {speed!r}

[world]
gps = "ideal"
packet_loss = "none"

[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[{north!r}, {east!r}]]
"""


def fly_lone_leg(leg: str, north: float, east: float, speed: float, seed: int = 0) -> LegResult:
    """Fly one UAV alone from the origin to ``(north, east)`` at ``speed`` m/s."""
    distance = math.hypot(north, east)
    scenario = load_scenario_text(_scenario_text(north, east, speed), f"calibration {leg}")
    run = run_virtual(simulate(scenario, seed))
    uav = run.metrics["uavs"][0]
    if not uav["reached_goal"] or uav["mission_time_s"] is None:
        raise RuntimeError(f"calibration {leg} at {speed} m/s: the UAV did not reach its goal")
    traj = run.trajectory
    flying = traj.in_states(("FLYING",))[:, 0]
    if not flying.any():
        raise RuntimeError(f"calibration {leg} at {speed} m/s: no FLYING samples")
    speed_h = np.hypot(traj.vn_mps[:, 0], traj.ve_mps[:, 0])
    return LegResult(
        leg=leg,
        distance_m=distance,
        max_speed_mps=speed,
        ideal_s=ideal_time_s(distance, speed),
        mission_time_s=float(uav["mission_time_s"]),
        cruise_mps=float(speed_h[flying].max()),
        path_length_m=float(uav["path_length_m"]),
    )


def fly_all(seed: int = 0) -> list[LegResult]:
    """Every leg of :data:`LEGS` at every speed of :data:`SPEEDS`."""
    return [fly_lone_leg(name, n, e, v, seed) for name, n, e in LEGS for v in SPEEDS]


def markdown_table(results: list[LegResult]) -> str:
    """The README's calibration table."""
    lines = [
        "| path | v (m/s) | ideal | agent (arrival) | difference | cruise | path flown |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        lines.append(
            f"| {r.leg} | {r.max_speed_mps:g} | {r.ideal_s:.2f} s | {r.mission_time_s:.2f} s "
            f"| {_pct(r.time_error)} | {r.cruise_mps:.3f} m/s ({_pct(r.cruise_error)}) "
            f"| {r.path_length_m:.2f} m |"
        )
    return "\n".join(lines)


def _pct(x: float) -> str:
    text = f"{100.0 * x:+.1f}"
    if text in ("+0.0", "-0.0"):
        text = "0.0"
    return f"{text} %".replace("-", "\u2212")
