"""After an ALARM a UAV that may still be airborne keeps broadcasting its last known
position, so that the others can still avoid it (a lost flight-controller link with an
autopilot failsafe that *holds* used to leave it hovering, silent, in their way)."""

from __future__ import annotations

import pytest
from fault_scenarios import ca2

from swarm_agent.config import load_scenario_text
from swarm_agent.core.mission import MissionState
from swarm_agent.experiments.runner import simulate
from swarm_agent.sim.vloop import run_virtual

HOLD = '[[fault]]\nkind = "link_drop"\nuav = 1\nat_s = 5.0\nfailsafe = "hold"\n'


def test_a_uav_hovering_after_a_lost_link_keeps_broadcasting() -> None:
    scenario = load_scenario_text(ca2(HOLD, limit_s=60.0), "beacon")
    run = run_virtual(simulate(scenario, 0))
    r1, r2 = run.results
    assert r1.final_state is MissionState.ALARM and "link" in (r1.alarm_reason or "")
    alarm_s = run.metrics["faults"]["mission_start_s"] + 5.0
    # It broadcast once per comm period until the run's end (the duration limit shuts
    # the agents down), not only until the ALARM. (With the shared radio channel the
    # UAVs are switched on up to one comm period apart: one frame fewer at most.)
    limit = scenario.duration_limit_s
    assert r1.radio_stats["frames_sent"] >= 0.9 * (limit - 10.0) - 1
    assert r1.radio_stats["frames_sent"] > alarm_s + 20
    # And the other UAV kept hearing it: its last report of UAV 1 is recent.
    assert r2.radio_stats["accepted"]["flocam"] >= 0.8 * r1.radio_stats["frames_sent"]


def test_the_beacon_lasts_as_long_as_the_uav_is_known_airborne() -> None:
    """Not a fixed 30 s: a UAV that lost its flight controller is broadcast until the
    run ends (it never landed), with an accuracy that grows while it may drift."""
    scenario = load_scenario_text(ca2(HOLD, limit_s=100.0), "beacon-long")
    run = run_virtual(simulate(scenario, 1, log_dir=None))
    r1, _ = run.results
    assert r1.final_state is MissionState.ALARM
    alarm_s = run.metrics["faults"]["mission_start_s"] + 5.0
    # Sent once per comm period from before the ALARM until the duration limit.
    assert r1.radio_stats["frames_sent"] >= 0.9 * (100.0 - 10.0)
    assert r1.radio_stats["frames_sent"] > alarm_s + 60


def test_the_beacon_accuracy_grows_while_the_flight_controller_is_silent() -> None:
    import asyncio

    from swarm_agent.core import messages as msg
    from swarm_agent.core.agent_rules import ALARM_DRIFT_MPS
    from swarm_agent.core.geo import Origin
    from swarm_agent.core.params import BehaviourParams
    from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
    from swarm_agent.runtime.agent import Agent
    from swarm_agent.runtime.config import AgentConfig
    from swarm_agent.vehicles.base import Telemetry
    from swarm_agent.vehicles.factory import open_vehicle

    origin = Origin(50.0, 10.0, 500.0)
    params = BehaviourParams(max_speed_mps=2.0)

    async def accuracies() -> list[float]:
        loop = asyncio.get_running_loop()
        cfg = AgentConfig(uav_id=1, origin=origin, goals_ne=((10.0, 0.0),), params=params)
        vehicle = open_vehicle("sim://?start=0,0", origin, params)
        agent = Agent(
            cfg,
            vehicle,
            MemoryRadio(MemoryMedium(), 1),
            msg.Keyring({1: bytes(32)}),
            wall=lambda: 1.8e9 + loop.time(),
        )
        agent._loop = loop
        out = []
        for link_ok, age in ((True, 0.0), (False, 2.0), (False, 12.0)):
            t = Telemetry(
                loop.time() - age,
                (0.0, 0.0, -10.0),
                50.0,
                10.0,
                510.0,
                (1.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                1.0,
                True,
                True,
                90.0,
                "OFFBOARD",
                link_ok,
            )
            agent.core.on_telemetry(t, loop.time())
            m = agent.core.flocam(loop.time(), agent.wall())
            assert m is not None
            out.append(m.gps_hacc_m)
        return out

    fresh, lost, later = run_virtual(accuracies())
    assert fresh == 1.0
    assert lost > fresh + 2.0  # widened by how far it may have flown since
    drift = [min(age * ALARM_DRIFT_MPS, 2.0 * 1.0) for age in (2.0, 12.0)]  # capped at 2σ
    assert later - lost == pytest.approx(drift[1] - drift[0]) and later > lost
