"""The race when offboard starts: the autopilot acknowledges OFFBOARD at once, but its
heartbeat shows the new mode only later. One agent flies the simulated autopilot (in
this process, real MAVSDK over UDP on loopback) set to report its mode 1.25 s late —
longer than the 1 s the agent used to allow — and must not raise ALARM; a pilot who
takes over after OFFBOARD showed still raises it."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

import pytest
from netutil import free_udp_port

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.sitl.autopilot_sim import AutopilotSim, SimConfig

pytestmark = pytest.mark.sitl

ORIGIN = Origin(47.397742, 8.545594, 488.0)
PARAMS = BehaviourParams(max_speed_mps=2.0, altitude_m=3.0)
FAST = {"MPC_TKO_SPEED": 3.0, "MPC_LAND_SPEED": 3.0}
DELAY_S = 1.25


@dataclass
class Timeline:
    """What the agent saw, sampled every 20 ms: (loop time, flight mode)."""

    modes: list[tuple[float, str]] = field(default_factory=list)
    acked_s: float | None = None

    def first(self, mode: str, after_s: float) -> float | None:
        return next((t for t, m in self.modes if m == mode and t >= after_s), None)


async def watch(agent: Agent, timeline: Timeline) -> None:
    loop = asyncio.get_running_loop()
    while True:
        t = agent.telem
        if t is not None:
            timeline.modes.append((loop.time(), t.flight_mode))
        if timeline.acked_s is None and agent.mode_watch.started_s is not None:
            timeline.acked_s = agent.mode_watch.started_s
        await asyncio.sleep(0.02)


@contextlib.asynccontextmanager
async def flight(goal: tuple[float, float]) -> AsyncIterator[tuple[Agent, AutopilotSim]]:
    from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle

    port = free_udp_port()
    sim = AutopilotSim(
        SimConfig(
            connect=f"udpout://127.0.0.1:{port}",
            sysid=1,
            origin=ORIGIN,
            params=FAST,
            mode_report_delay_s=DELAY_S,
        )
    )
    stop = asyncio.Event()
    sim_task = asyncio.create_task(sim.run(stop))
    loop = asyncio.get_running_loop()
    cfg = AgentConfig(uav_id=1, origin=ORIGIN, goals_ne=(goal,), params=PARAMS, auto_start=True)
    vehicle = MavsdkVehicle(f"udpin://127.0.0.1:{port}", ORIGIN, connect_timeout_s=20.0)
    agent = Agent(
        cfg,
        vehicle,
        MemoryRadio(MemoryMedium(), 1),
        msg.Keyring({1: bytes(range(32))}),
        wall=lambda: 1.8e9 + loop.time(),
    )
    try:
        yield agent, sim
    finally:
        await vehicle.close()
        stop.set()
        await asyncio.wait_for(sim_task, 20.0)


async def test_offboard_shown_late_is_waited_for() -> None:
    timeline = Timeline()
    async with flight((8.0, 0.0)) as (agent, _sim):
        watcher = asyncio.create_task(watch(agent, timeline))
        try:
            result = await asyncio.wait_for(agent.run(), 120.0)
        finally:
            watcher.cancel()
    assert result.alarm_reason is None, result.alarm_reason
    assert result.final_state is MissionState.DONE and result.reached_goal
    # The race really ran: OFFBOARD showed later than the old 1 s grace after the ack.
    assert timeline.acked_s is not None
    shown = timeline.first("OFFBOARD", timeline.acked_s)
    assert shown is not None and shown - timeline.acked_s > 1.0
    # And the grace came from the measured heartbeat (about 1 Hz): 3 periods, >= 2.5 s.
    assert agent.mode_watch.period_s >= 0.8
    assert agent.mode_watch.grace_s >= 2.5


async def test_a_pilot_taking_over_after_offboard_showed_still_alarms() -> None:
    timeline = Timeline()
    async with flight((60.0, 0.0)) as (agent, sim):
        watcher = asyncio.create_task(watch(agent, timeline))
        run = asyncio.create_task(agent.run())
        try:
            # Wait until the agent has seen OFFBOARD, then the pilot switches to POSCTL.
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 90.0
            while not agent.mode_watch.seen:
                assert loop.time() < deadline and not run.done()
                await asyncio.sleep(0.05)
            sim.core.set_mode(loop.time(), "POSCTL")
            taken_s = loop.time()
            result = await asyncio.wait_for(run, 120.0)
        finally:
            watcher.cancel()
            run.cancel()
    assert result.final_state is MissionState.ALARM
    assert result.alarm_reason == "flight mode changed to POSCTL (pilot took over?)"
    # At once when it showed: not after a grace on top of the report's own delay.
    shown = timeline.first("POSCTL", taken_s)
    assert shown is not None and shown - taken_s >= DELAY_S - 0.1
    alarm_s = next(tr.time_s for tr in agent.mission.history if tr.new is MissionState.ALARM)
    assert alarm_s - shown < agent.mode_watch.grace_s
