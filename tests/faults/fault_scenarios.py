"""Scenario texts shared by the fault tests (ca2 at 2 m/s, reaction distance 10 m)."""

from __future__ import annotations

from typing import Any

from swarm_agent.config import load_scenario_text
from swarm_agent.experiments.runner import run_scenario


def ca2(faults: str = "", *, packet_loss: str = '"xbee"', limit_s: float = 110.0) -> str:
    """Two UAVs head-on, 40 m apart (SPEC §9 ca2), measured GPS, plus ``faults``."""
    return f"""\
name = "ca2_faults"
duration_limit_s = {limit_s}
[defaults]
max_speed_mps = 2.0
reaction_distance_m = 10.0
safety_distance_m = 5.0
comm_period_s = 1.0
[world]
gps = "measured"
packet_loss = {packet_loss}
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[40.0, 0.0]]
[[uav]]
id = 2
start = [40.0, 0.0]
goals = [[0.0, 0.0]]
{faults}"""


def solo(faults: str) -> str:
    """One UAV flying 30 m north: the cheapest run in which an agent can fail."""
    return f"""\
name = "solo_faults"
duration_limit_s = 80
[defaults]
max_speed_mps = 2.0
[world]
gps = "measured"
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[30.0, 0.0]]
{faults}"""


def fly(text: str, seed: int = 1) -> dict[str, Any]:
    """Simulate the scenario text; its metrics.json document."""
    return run_scenario(load_scenario_text(text, "test.toml"), seed)
