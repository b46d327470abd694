"""The run plan: a scenario turned into each UAV's origin, goals, behaviour and limits."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_agent.config.plan import geofence_radius_m, plan_run, scenario_origin
from swarm_agent.config.scenario import load_scenario, load_scenario_text

ROOT = Path(__file__).resolve().parents[2]


def test_plan_of_a_chapter5_scenario() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "ca4" / "ca4_v2_r10.toml")
    plan = plan_run(scenario)
    assert plan.origin == scenario_origin(scenario)
    assert [u.id for u in plan.uavs] == [1, 2, 3, 4]
    one = plan.uavs[0]
    assert one.start_ne == (-10.0, -10.0)
    assert one.goals_ne == ((10.0, 10.0),)
    assert one.params == scenario.params_for(1)
    assert one.behaviour["max_speed_mps"] == 2.0
    # The farthest point is 14.1 m out: the 200 m floor applies.
    assert one.geofence_radius_m == 200.0
    assert one.max_altitude_m == pytest.approx(one.params.altitude_m + 50.0)
    assert one.min_altitude_m == pytest.approx(min(2.0, one.params.altitude_m / 2.0))


def test_geofence_grows_with_the_scenario() -> None:
    text = """
name = "far"
duration_limit_s = 10
[defaults]
planner = "orca"
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[300.0, 400.0]]
"""
    scenario = load_scenario_text(text)
    assert geofence_radius_m(scenario) == pytest.approx(2.0 * 500.0 + 50.0)
    (uav,) = plan_run(scenario).uavs
    assert uav.behaviour == {"planner": "orca"}
