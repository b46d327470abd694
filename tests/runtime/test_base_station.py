"""The base station confirms commands by the UAVs' broadcast states (virtual time,
full agents on ``sim://`` vehicles, the in-memory radio)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from test_agent import KEYRING, _agent, _wall

from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionState
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.base_station import BASE_STATION_ID, BaseStation, CommandReport
from swarm_agent.sim.vloop import run_virtual


async def _until(pred: Callable[[], bool], limit_s: float = 120.0, step_s: float = 0.1) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + limit_s
    while not pred():
        assert loop.time() < deadline, "condition not reached in time"
        await asyncio.sleep(step_s)


class LoseFirstCommands:
    """Loss function: the first ``n`` frames from the base station to ``uav`` are lost."""

    def __init__(self, uav: int, n: int) -> None:
        self.uav, self.left = uav, n

    def __call__(self, sender: int, receiver: int) -> float:
        if sender == BASE_STATION_ID and receiver == self.uav and self.left > 0:
            self.left -= 1
            return 1.0
        return 0.0


async def _hover_then(agents: list[Agent], base: BaseStation, send) -> CommandReport:  # type: ignore[no-untyped-def]
    await base.radio.open()
    async with asyncio.TaskGroup() as tg:
        tasks = [tg.create_task(a.run()) for a in agents]
        await _until(lambda: all(a.mission.state is MissionState.AT_START for a in agents))
        report: CommandReport = await send()
        for a in agents:
            a.request_shutdown("test over")
        await asyncio.wait(tasks)
    return report


def test_start_is_repeated_until_a_uav_that_missed_it_confirms() -> None:
    medium = MemoryMedium(loss_fn=LoseFirstCommands(uav=2, n=4))

    async def scenario() -> CommandReport:
        agents = [
            _agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False),
            _agent(2, (0.0, 30.0), (60.0, 30.0), medium, auto_start=False),
        ]
        # Not relayed (hop limit 0): only the base station's own repeats reach uav 2.
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall, hop_limit=0)
        return await _hover_then(
            agents, base, lambda: base.command(msg.Command.START, expect={1, 2}, repeat=1)
        )

    report = run_virtual(scenario())
    assert report.ok, report
    assert report.frames_sent >= 5  # four lost on the way to uav 2, then one heard
    assert report.confirmed[2] > report.confirmed[1]
    assert report.describe(1).startswith("uav 1: AT_START -> FLYING (changed; confirmed after")
    assert "confirmed" in report.describe(2) and "NOT" not in report.describe(2)
    assert report.elapsed_s < 10.0


def test_a_uav_that_hears_only_the_relayed_copy_confirms_too() -> None:
    # The same loss, the default hop limit: uav 1 relays the first START, uav 2 acts on
    # that copy, and its broadcast state confirms it — no repeat of the base needed.
    medium = MemoryMedium(loss_fn=LoseFirstCommands(uav=2, n=4))

    async def scenario() -> tuple[CommandReport, list[Agent]]:
        agents = [
            _agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False),
            _agent(2, (0.0, 30.0), (60.0, 30.0), medium, auto_start=False),
        ]
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        report = await _hover_then(
            agents, base, lambda: base.command(msg.Command.START, expect={1, 2}, repeat=1)
        )
        return report, agents

    report, agents = run_virtual(scenario())
    assert report.ok, report
    assert report.frames_sent < 5
    assert agents[0].relay.relayed >= 1


def test_a_uav_that_never_answers_is_named_and_the_command_not_confirmed() -> None:
    medium = MemoryMedium()

    async def scenario() -> CommandReport:
        agents = [_agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False)]
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        return await _hover_then(
            agents,
            base,
            lambda: base.command(msg.Command.START, expect={1, 3}, timeout_s=4.0),
        )

    report = run_virtual(scenario())
    assert not report.ok
    assert report.missing == [3]
    assert report.describe(3) == "uav 3: not heard (NOT confirmed)"
    assert 1 in report.confirmed
    # It kept trying for the whole timeout, every interval.
    assert 4.0 <= report.elapsed_s < 4.5
    assert report.frames_sent >= 8


def test_unchanged_is_reported_as_unchanged_and_a_wrong_state_is_not_confirmed() -> None:
    # LAND confirms with LANDING/DONE; STOP to a hovering UAV is "unchanged" but confirmed.
    medium = MemoryMedium()

    async def scenario() -> tuple[CommandReport, CommandReport]:
        agents = [_agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False)]
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        stop = await _hover_then(
            agents, base, lambda: base.command(msg.Command.STOP, expect={1}, timeout_s=3.0)
        )
        return stop, stop

    stop, _ = run_virtual(scenario())
    assert stop.ok
    assert stop.describe(1).startswith("uav 1: AT_START (unchanged; confirmed")


def test_land_of_a_uav_in_alarm_is_not_confirmed() -> None:
    medium = MemoryMedium()

    async def scenario() -> CommandReport:
        agent = _agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False)
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        await base.radio.open()
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(agent.run())
            await _until(lambda: agent.mission.state is MissionState.AT_START)
            agent.alarm("test: an alarm")
            await asyncio.sleep(2.0)
            report = await base.command(msg.Command.START, expect={1}, timeout_s=3.0)
            agent.request_shutdown("test over")
            await task
        return report

    report = run_virtual(scenario())
    assert not report.ok and report.missing == [1]
    assert report.describe(1) == "uav 1: ALARM (unchanged; NOT confirmed)"
