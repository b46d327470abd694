"""Two agents fly the ca2 geometry over emulated XBee modules: the real digi-xbee and
pyserial code paths carry every FLOCAM frame (real time, since the emulator is)."""

from __future__ import annotations

import asyncio
import math
import time

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.xbee import XBeeRadio
from swarm_agent.radios.xbee_emulator import XBeeEmulator
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.vehicles.factory import open_vehicle

ORIGIN = Origin(50.685, 10.938, 510.0)
KEYRING = msg.Keyring({1: bytes(range(32))})
# Low altitude and a short crossing keep the real-time test short.
PARAMS = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0, altitude_m=3.0)
STARTS = [(0.0, 0.0), (30.0, 0.0)]
GOALS = [(30.0, 0.0), (0.0, 0.0)]


async def _fly(ports: list[str]) -> tuple[list[Agent], float]:
    agents = []
    for k, (start, goal) in enumerate(zip(STARTS, GOALS, strict=True)):
        cfg = AgentConfig(
            uav_id=k + 1, origin=ORIGIN, goals_ne=(goal,), params=PARAMS, auto_start=True
        )
        vehicle = open_vehicle(f"sim://?start={start[0]},{start[1]}&gps=ideal", ORIGIN, PARAMS)
        agents.append(Agent(cfg, vehicle, XBeeRadio(ports[k]), KEYRING, wall=time.time))
    closest = math.inf

    async def watch() -> None:
        nonlocal closest
        while True:
            await asyncio.sleep(0.1)
            t = [a.telem for a in agents]
            if all(x is not None and x.in_air for x in t):
                p = [x.position_ned for x in t if x is not None]
                closest = min(closest, math.dist(p[0][:2], p[1][:2]))

    async with asyncio.timeout(120):
        async with asyncio.TaskGroup() as tg:
            runs = [tg.create_task(a.run()) for a in agents]
            watcher = tg.create_task(watch())
            await asyncio.wait(runs)
            watcher.cancel()
    return agents, closest


def test_two_agents_fly_ca2_over_emulated_xbees() -> None:
    with XBeeEmulator(2, escaped=True) as emu:
        agents, closest = asyncio.run(_fly(emu.ports))
    for a in agents:
        assert a.mission.state is MissionState.DONE, a.mission.alarm_reason
        assert a.mission.finished
        # Each heard the other over the XBee link, and nothing was rejected.
        assert a.counters.get("flocam", 0) >= 10
        assert sum(a.verifier.counts.values()) == 0
        assert a.radio.stats.frames_sent >= 10
    assert closest > PARAMS.safety_distance_m
