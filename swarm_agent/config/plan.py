"""One run's plan: a scenario turned into what each of its UAVs flies with (origin, goals,
behaviour, safety limits), the same for the simulator and SITL."""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm_agent.config.scenario import Scenario, UavSpec
from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams

#: The geofence never closer than this, m (a small scenario still has room to avoid).
MIN_GEOFENCE_M = 200.0
#: Margin of the geofence beyond twice the farthest start or goal, m.
GEOFENCE_MARGIN_M = 50.0
#: Headroom of the altitude band above the flight altitude, m.
ALTITUDE_HEADROOM_M = 50.0


@dataclass(frozen=True, slots=True)
class UavPlan:
    """What one UAV of a run flies with."""

    id: int
    flock: int
    start_ne: tuple[float, float]
    goals_ne: tuple[tuple[float, float], ...]
    params: BehaviourParams
    behaviour: dict[str, float | str]
    """The scenario's behaviour keys for this UAV (``[defaults]`` and its own), as set."""
    geofence_radius_m: float
    min_altitude_m: float
    max_altitude_m: float


@dataclass(frozen=True, slots=True)
class RunPlan:
    """A scenario's origin and every UAV's plan, in the scenario's order."""

    scenario: Scenario
    origin: Origin
    uavs: tuple[UavPlan, ...]


def scenario_origin(scenario: Scenario) -> Origin:
    """The geodetic origin of the scenario's NED frame."""
    o = scenario.world.origin
    return Origin(float(o.lat_deg), float(o.lon_deg), float(o.alt_amsl_m))


def geofence_radius_m(scenario: Scenario) -> float:
    """Twice the farthest start or goal from the origin plus a margin, at least 200 m."""
    extent = max(
        math.hypot(float(p[0]), float(p[1])) for u in scenario.uavs for p in [u.start, *u.goals]
    )
    return float(max(MIN_GEOFENCE_M, 2.0 * extent + GEOFENCE_MARGIN_M))


def plan_uav(scenario: Scenario, spec: UavSpec, fence_m: float) -> UavPlan:
    """The plan of one UAV of ``scenario`` inside a geofence of ``fence_m``."""
    params = scenario.params_for(spec)
    alt = params.altitude_m
    return UavPlan(
        id=int(spec.id),
        flock=int(spec.flock),
        start_ne=(float(spec.start[0]), float(spec.start[1])),
        goals_ne=tuple((float(g[0]), float(g[1])) for g in spec.goals),
        params=params,
        behaviour={
            k: v if isinstance(v, str) else float(v)
            for k, v in (
                scenario.defaults.behaviour_overrides() | spec.behaviour_overrides()
            ).items()
        },
        geofence_radius_m=fence_m,
        min_altitude_m=float(min(2.0, alt / 2.0)),
        max_altitude_m=float(alt + ALTITUDE_HEADROOM_M),
    )


def plan_run(scenario: Scenario) -> RunPlan:
    """Every UAV's plan for one run of ``scenario``."""
    fence = geofence_radius_m(scenario)
    return RunPlan(
        scenario,
        scenario_origin(scenario),
        tuple(plan_uav(scenario, u, fence) for u in scenario.uavs),
    )
