"""The command relay: agents pass on each accepted START/STOP/LAND once, as the
original bytes, so that a command reaches UAVs that cannot hear the base station."""

from __future__ import annotations

import asyncio

import pytest

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent, AgentResult
from swarm_agent.runtime.base_station import BASE_STATION_ID, BaseStation
from swarm_agent.runtime.config import AgentConfig, SafetyLimits
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.factory import open_vehicle

ORIGIN = Origin(50.685, 10.938, 510.0)
KEYRING = msg.Keyring({1: bytes(range(32))})
EPOCH = 1.8e9
PARAMS = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0, safety_distance_m=5.0)
SPACING_M = 200.0  # far apart: the planner never sees a neighbour as a risk


def _wall() -> float:
    return EPOCH + asyncio.get_running_loop().time()


def _agent(uav_id: int, medium: MemoryMedium) -> Agent:
    start = (0.0, SPACING_M * uav_id)
    cfg = AgentConfig(
        uav_id=uav_id,
        origin=ORIGIN,
        goals_ne=((200.0, start[1]),),  # far: still flying when LAND comes
        params=PARAMS,
        auto_start=False,
        safety=SafetyLimits(geofence_radius_m=10_000.0),
    )
    vehicle = open_vehicle(f"sim://?start={start[0]},{start[1]}&gps=ideal", ORIGIN, PARAMS)
    return Agent(cfg, vehicle, MemoryRadio(medium, uav_id), KEYRING, wall=_wall)


def _chain_medium() -> MemoryMedium:
    """Node k hears only nodes k−1 and k+1 (node 0: the base station)."""
    return MemoryMedium(loss_fn=lambda s, r: 0.0 if abs(s - r) == 1 else 1.0)


async def _until(pred: object, timeout_s: float) -> None:
    assert callable(pred)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not pred() and loop.time() < deadline:  # noqa: ASYNC110 (virtual time)
        await asyncio.sleep(0.1)


def _fly_chain(n: int, hop_limit: int) -> tuple[list[AgentResult], list[Agent], list[str]]:
    """A chain of ``n`` UAVs; the base station sends START once, then LAND once."""
    medium = _chain_medium()

    async def scenario() -> tuple[list[AgentResult], list[Agent], list[str]]:
        agents = [_agent(k, medium) for k in range(1, n + 1)]
        base = BaseStation(
            MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall, hop_limit=hop_limit
        )
        await base.radio.open()
        states: list[str] = []
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(a.run()) for a in agents]
            await _until(
                lambda: all(a.mission.state is MissionState.AT_START for a in agents), 60.0
            )
            await base.radio.send(base.service_frame(msg.Command.START))
            await asyncio.sleep(5.0)
            states = [a.mission.state.name for a in agents]
            await base.radio.send(base.service_frame(msg.Command.LAND))
            await asyncio.sleep(30.0)
            for a, t in zip(agents, tasks, strict=True):
                if not t.done():
                    a.request_shutdown("test over")
            results = [await t for t in tasks]
        return results, agents, states

    return run_virtual(scenario())


def test_a_chain_where_only_the_first_hears_the_base_station_starts_and_lands() -> None:
    results, agents, states = _fly_chain(5, hop_limit=8)
    assert states == ["FLYING"] * 5, states
    for r, a in zip(results, agents, strict=True):
        assert r.final_state is MissionState.DONE
        assert not r.reached_goal  # landed on LAND, before the goal
        assert a.counters["service"] == 2  # START and LAND, once each
        # Each command passed on once; the copies heard back were replays.
        assert a.relay.relayed == 2
        assert r.radio_stats["relayed"] == 2
    # The middle agents heard the copy of the agent after them too: rejected replays.
    assert all(a.verifier.counts["replay"] >= 2 for a in agents[:-1])


@pytest.mark.parametrize("hop_limit", [0, 2])
def test_the_signed_hop_limit_bounds_the_flood(hop_limit: int) -> None:
    _, agents, states = _fly_chain(5, hop_limit=hop_limit)
    reached = hop_limit + 1  # the first hears the base station, then hop_limit relays
    assert states == ["FLYING"] * reached + ["AT_START"] * (5 - reached), states
    relayed = [a.relay.relayed for a in agents]
    assert relayed == [2] * hop_limit + [0] * (5 - hop_limit), relayed


def test_forged_replayed_and_altered_commands_are_not_relayed() -> None:
    # The observer (99) hears the agent and the base station, not the attacker (77).
    medium = MemoryMedium(loss_fn=lambda s, r: 1.0 if (s, r) == (77, 99) else 0.0)
    heard: list[bytes] = []

    async def scenario() -> Agent:
        agent = _agent(1, medium)
        attacker = MemoryRadio(medium, 77)
        observer = MemoryRadio(medium, 99)
        await attacker.open()
        await observer.open()

        async def listen() -> None:
            async for f in observer.frames():
                if f[2] == msg.MsgType.SERVICE:
                    heard.append(f)

        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        await base.radio.open()
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(agent.run())
            listener = tg.create_task(listen())
            await _until(lambda: agent.mission.state is MissionState.AT_START, 60.0)
            heard.clear()
            # Forged: the right layout, another key.
            forged = msg.Service(BASE_STATION_ID, 5, _wall(), msg.Command.START, 0, 8)
            await attacker.send(msg.encode(forged, msg.Keyring({1: bytes(32)})))
            await asyncio.sleep(1.0)
            assert agent.mission.state is MissionState.AT_START
            assert heard == [] and agent.relay.relayed == 0
            genuine = base.service_frame(msg.Command.STOP)  # harmless at the start
            await attacker.send(genuine[:-1] + bytes((9,)))  # hop count above the limit
            await asyncio.sleep(1.0)
            assert heard == []
            assert agent.verifier.counts["bad_value"] == 1
            heard.clear()
            await base.radio.send(genuine)
            await asyncio.sleep(1.0)
            # The observer heard the base station's frame and one relay copy.
            assert heard == [genuine, genuine[:-1] + b"\x01"], heard
            heard.clear()
            for replay in (genuine, genuine[:-1] + b"\x00", genuine[:-1] + b"\x01"):
                await attacker.send(replay)
            await asyncio.sleep(1.0)
            assert heard == []
            assert agent.verifier.counts["replay"] == 3
            assert agent.relay.relayed == 1
            agent.request_shutdown("test over")
            await task
            listener.cancel()
        return agent

    agent = run_virtual(scenario())
    assert agent.counters["service"] == 1
