"""The flight step still stops the UAV where SPEC §3.9/§5.6 say, now that the agent plans
from its predicted position (core/lead.py): a fast flock member catching up with a slow
one ahead (0.1 m/s, so the stop is set by the step rule, not by the conservative dead
reckoning of a moving member) stops at the desired flock distance behind it, through the
full agent. (With the waypoint pushed 0.9 m further than the step, it came to 4.3 m.)"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_agent.config import load_scenario_text
from swarm_agent.experiments.runner import simulate
from swarm_agent.sim.vloop import run_virtual

CATCH_UP = """name = "catch-up"
duration_limit_s = 50
[defaults]
max_speed_mps = 3.0
reaction_distance_m = 10.0
[world]
gps = "ideal"
packet_loss = "none"
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[60.0, 0.0]]
flock = 1
[[uav]]
id = 2
start = [25.0, 0.0]
goals = [[60.0, 0.0]]
flock = 1
max_speed_mps = 0.1
"""


@pytest.mark.parametrize("seed", [0, 1])
def test_a_fast_member_stops_at_the_desired_distance_behind_a_slow_one(seed: int) -> None:
    scenario = load_scenario_text(CATCH_UP, "catch-up")
    run = run_virtual(simulate(scenario, seed))
    desired = scenario.params_for(scenario.uavs[0]).desired_flock_distance_m  # 7 m
    tr = run.trajectory
    both = tr.in_states(("FLYING",)).all(axis=1)
    gap = np.hypot(tr.north_m[:, 0] - tr.north_m[:, 1], tr.east_m[:, 0] - tr.east_m[:, 1])
    speed1 = np.hypot(tr.vn_mps[:, 0], tr.ve_mps[:, 0])
    # It came at full speed (18 m to close) ...
    assert speed1[both].max() >= 0.97 * 3.0
    # ... and stopped behind the slow member at the desired distance, not a lead's
    # worth of flight (3 m/s × 0.15–0.3 s) inside it.
    assert gap[both].min() >= desired - 0.25, gap[both].min()
    # It did catch up: the gap closed to the desired distance, it did not hang back.
    assert gap[both].min() <= desired + 0.5
