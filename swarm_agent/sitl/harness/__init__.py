"""Software in the loop: a scenario (SPEC §10) flown in real time by real processes, an
autopilot and an agent per UAV on a loopback UDP radio.

More in docs/modules.md."""

from swarm_agent.sitl.harness.analysis import (
    FC_PREFIX,
    SAMPLE_PERIOD_S,
    build_trajectory,
    setpoint_stats,
    state_at,
)
from swarm_agent.sitl.harness.logs import AgentTrack, JsonlTail, TruthTrack
from swarm_agent.sitl.harness.options import FAST_AUTOPILOT_PARAMS, SitlError, SitlOptions
from swarm_agent.sitl.harness.ports import PORT_RANGE, pick_ports, port_free
from swarm_agent.sitl.harness.processes import Child, kill_all
from swarm_agent.sitl.harness.profiles import profile_document
from swarm_agent.sitl.harness.run import (
    BEFORE_START,
    MISSION_OVER,
    POLL_S,
    RADIO_BROADCAST_ADDR,
    SitlHarness,
    SitlRun,
    run_sitl,
    write_outputs,
)
from swarm_agent.sitl.harness.slots import UavSlot, kill_all_of

__all__ = [
    "BEFORE_START",
    "FAST_AUTOPILOT_PARAMS",
    "FC_PREFIX",
    "MISSION_OVER",
    "POLL_S",
    "PORT_RANGE",
    "RADIO_BROADCAST_ADDR",
    "SAMPLE_PERIOD_S",
    "AgentTrack",
    "Child",
    "JsonlTail",
    "SitlError",
    "SitlHarness",
    "SitlOptions",
    "SitlRun",
    "TruthTrack",
    "UavSlot",
    "build_trajectory",
    "kill_all",
    "kill_all_of",
    "pick_ports",
    "port_free",
    "profile_document",
    "run_sitl",
    "setpoint_stats",
    "state_at",
    "write_outputs",
]
