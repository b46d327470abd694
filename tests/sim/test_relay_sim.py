"""The command relay in the simulator: 50 UAVs in a 200 m square around the base
station, radio loss ``xbee`` (nothing beyond 100 m) — START and LAND reach them all."""

from __future__ import annotations

import math
from pathlib import Path

from swarm_agent.config.scenario import load_scenario
from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionState
from swarm_agent.experiments.runner import simulate
from swarm_agent.sim.vloop import run_virtual

SCENARIO = Path(__file__).parents[2] / "scenarios/relay/random50_200m_v2_r10_s1.toml"


def test_fifty_uavs_beyond_the_base_stations_reach_all_start_and_land_on_base_land() -> None:
    scenario = load_scenario(SCENARIO)
    far = [u for u in scenario.uavs if (u.start[0] ** 2 + u.start[1] ** 2) ** 0.5 > 100.0]
    assert len(far) >= 5  # some start out of the base station's radio reach
    land_at_s = 15.0
    run = run_virtual(simulate(scenario, 3, base_commands=[(land_at_s, msg.Command.LAND)]))
    path = {u.id: math.dist(u.start, u.goals[0]) for u in scenario.uavs}
    landed_on_command = 0
    for a in run.results:
        assert a.final_state is MissionState.DONE, (a.uav_id, a.final_state, a.alarm_reason)
        if path[a.uav_id] > 2.0 * (land_at_s + 5.0):  # could not have arrived by then
            assert not a.reached_goal, a.uav_id
            # The mission clock (from offboard, ≈ 1 s after START) stopped at LAND.
            assert land_at_s - 3.0 < a.mission_time_s < land_at_s + 1.0, a
            landed_on_command += 1
    assert landed_on_command >= 30
    assert not run.timed_out
    # Every UAV flew: it left its start.
    flew = run.trajectory.in_states({"FLYING"}).any(axis=0)
    assert flew.all(), [u for u, f in zip(run.trajectory.uav_ids, flew, strict=True) if not f]
    relayed = run.metrics["radio"]["relayed"]
    # Each UAV passes on each command frame it accepts once: START (once at least) and LAND.
    assert 2 * len(run.results) <= relayed <= 4 * len(run.results)
