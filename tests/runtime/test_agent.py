"""Agents wired together through the in-memory radio, flying ``sim://`` vehicles in
virtual time: the full runtime (coroutines, table, state machine, planner)."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path

import pytest

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent, AgentResult
from swarm_agent.runtime.base_station import BaseStation
from swarm_agent.runtime.config import AgentConfig, LogSettings
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.factory import open_vehicle

ORIGIN = Origin(50.685, 10.938, 510.0)
KEYRING = msg.Keyring({1: bytes(range(32))})
EPOCH = 1.8e9
PARAMS = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0, safety_distance_m=5.0)


def _wall() -> float:
    return EPOCH + asyncio.get_running_loop().time()


def _agent(
    uav_id: int,
    start: tuple[float, float],
    goal: tuple[float, float],
    medium: MemoryMedium,
    *,
    auto_start: bool = True,
    log_dir: Path | None = None,
    params: BehaviourParams = PARAMS,
) -> Agent:
    cfg = AgentConfig(
        uav_id=uav_id,
        origin=ORIGIN,
        goals_ne=(goal,),
        params=params,
        auto_start=auto_start,
        logging=LogSettings(dir=log_dir),
    )
    vehicle = open_vehicle(f"sim://?start={start[0]},{start[1]}&gps=ideal", ORIGIN, params)
    return Agent(cfg, vehicle, MemoryRadio(medium, uav_id), KEYRING, wall=_wall)


class Tracker:
    """Samples the agents' own telemetry (what they fly) at 10 Hz."""

    def __init__(self, agents: list[Agent]):
        self.agents = agents
        self.min_distance = math.inf
        self.tracks: dict[int, list[tuple[float, float]]] = {a.cfg.uav_id: [] for a in agents}

    async def run(self) -> None:
        while True:
            await asyncio.sleep(0.1)
            flying = [a for a in self.agents if a.mission.state is MissionState.FLYING]
            pos = {}
            for a in self.agents:
                if a.telem is not None and a.mission.state is MissionState.FLYING:
                    p = a.telem.position_ned
                    pos[a.cfg.uav_id] = (p[0], p[1])
                    self.tracks[a.cfg.uav_id].append(pos[a.cfg.uav_id])
            ids = sorted(pos)
            for i, a in enumerate(ids):
                for b in ids[i + 1 :]:
                    d = math.dist(pos[a], pos[b])
                    self.min_distance = min(self.min_distance, d)
            if not flying and all(a.mission.state is MissionState.DONE for a in self.agents):
                return


async def _fly_all(
    agents: list[Agent], limit_s: float = 200.0
) -> tuple[list[AgentResult], Tracker]:
    tracker = Tracker(agents)
    async with asyncio.timeout(limit_s):
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(a.run()) for a in agents]
            tr = tg.create_task(tracker.run())
            await asyncio.wait(tasks)
            tr.cancel()
    return [t.result() for t in tasks], tracker


def _right_deviation(track: list[tuple[float, float]], start, goal) -> float:
    """Largest signed lateral offset from the straight start→goal line (+ = right)."""
    dn, de = goal[0] - start[0], goal[1] - start[1]
    length = math.hypot(dn, de)
    un, ue = dn / length, de / length
    best = 0.0
    for n, e in track:
        rn, re = n - start[0], e - start[1]
        # right of the direction (un, ue) is (-ue, un) in (north, east)
        lateral = rn * (-ue) + re * un
        if abs(lateral) > abs(best):
            best = lateral
    return best


def _check_crossing(starts, goals, results, tracker, safety=5.0):
    for r in results:
        assert r.final_state is MissionState.DONE, r
        assert r.reached_goal
        assert r.mission_time_s > 0
    assert tracker.min_distance > safety
    for a_id, (s, g) in enumerate(zip(starts, goals, strict=True), start=1):
        dev = _right_deviation(tracker.tracks[a_id], s, g)
        assert dev > 0.5, f"uav {a_id} deviated {dev:.2f} m (negative = left)"


def test_two_agents_head_on_ca2_pass_on_the_right(tmp_path: Path) -> None:
    medium = MemoryMedium()
    starts = [(0.0, 0.0), (40.0, 0.0)]
    goals = [(40.0, 0.0), (0.0, 0.0)]
    agents = [
        _agent(i + 1, s, g, medium, log_dir=tmp_path)
        for i, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]
    results, tracker = run_virtual(_fly_all(agents))
    _check_crossing(starts, goals, results, tracker)
    assert (tmp_path / "uav1.jsonl").stat().st_size > 0


def test_four_agents_ca4_crossing() -> None:
    medium = MemoryMedium()
    starts = [(-10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (10.0, -10.0)]
    goals = [(10.0, 10.0), (10.0, -10.0), (-10.0, -10.0), (-10.0, 10.0)]
    agents = [
        _agent(i + 1, s, g, medium) for i, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]
    results, tracker = run_virtual(_fly_all(agents))
    _check_crossing(starts, goals, results, tracker)


def test_base_station_start_stop_land() -> None:
    medium = MemoryMedium()

    async def scenario() -> tuple[AgentResult, list[str]]:
        agent = _agent(1, (0.0, 0.0), (60.0, 0.0), medium, auto_start=False)
        base = BaseStation(MemoryRadio(medium, 0), KEYRING, wall=_wall)
        await base.radio.open()
        seen: list[str] = []
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(agent.run())
            report = await base.command(msg.Command.START, listen_before_s=30.0)
            seen.append(f"{report.before.get(1)}->{report.after.get(1)}")
            t_before = agent.mission.mission_time_s(asyncio.get_running_loop().time())
            report = await base.command(msg.Command.STOP)
            seen.append(f"{report.before.get(1)}->{report.after.get(1)}")
            # Holding: the mission clock does not run, the UAV does not move on.
            p0 = agent.telem.position_ned if agent.telem else None
            await asyncio.sleep(5.0)
            p1 = agent.telem.position_ned if agent.telem else None
            assert p0 is not None and p1 is not None
            assert math.dist(p0[:2], p1[:2]) < 1.0
            t_held = agent.mission.mission_time_s(asyncio.get_running_loop().time())
            assert t_held - t_before < 4.0
            report = await base.command(msg.Command.LAND)
            seen.append(f"{report.before.get(1)}->{report.after.get(1)}")
            result = await task
        return result, seen

    result, seen = run_virtual(scenario())
    assert seen[0] == "AT_START->FLYING"
    assert seen[1] == "FLYING->AT_START"
    assert seen[2].startswith("AT_START->")
    assert result.final_state is MissionState.DONE
    assert not result.reached_goal  # landed on command before the goal


def test_a_coroutine_that_raises_takes_the_agent_to_alarm_and_lands() -> None:
    medium = MemoryMedium()

    async def scenario() -> tuple[AgentResult, Agent]:
        agent = _agent(1, (0.0, 0.0), (60.0, 0.0), medium)
        calls = 0
        real_plan = agent._plan_once

        def failing_plan() -> None:
            nonlocal calls
            calls += 1
            if calls == 30:
                raise RuntimeError("planner bug")
            real_plan()

        agent._plan_once = failing_plan  # type: ignore[method-assign]
        return await agent.run(), agent

    result, agent = run_virtual(scenario())
    assert result.final_state is MissionState.ALARM
    assert result.alarm_reason is not None and "planner" in result.alarm_reason
    assert agent.mission.landed
    assert agent.telem is not None and not agent.telem.in_air
    # ALARM and the landing started within a second of the failure.
    alarm = next(t for t in agent.mission.history if t.new is MissionState.ALARM)
    flying = next(t for t in agent.mission.history if t.new is MissionState.FLYING)
    assert alarm.time_s - flying.time_s < 30 * PARAMS.planner_period_s + 1.0


def test_silent_neighbour_expires_and_forged_frames_are_dropped() -> None:
    medium = MemoryMedium()

    async def scenario() -> Agent:
        agent = _agent(1, (0.0, 0.0), (30.0, 0.0), medium)
        intruder = MemoryRadio(medium, 99)
        await intruder.open()
        wrong = msg.Keyring({1: bytes(32)})
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(agent.run())
            await asyncio.sleep(15.0)
            now_w = _wall()
            good = msg.Flocam(
                sender_id=7,
                message_id=5,
                timestamp_s=now_w,
                lat_deg=ORIGIN.lat_deg,
                lon_deg=ORIGIN.lon_deg,
                alt_amsl_m=ORIGIN.alt_amsl_m + 10,
            )
            frame = msg.encode(good, KEYRING)
            await intruder.send(frame)
            await asyncio.sleep(0.05)
            assert agent.table.get(7) is not None
            await intruder.send(frame)  # replay
            forged = msg.encode(replace(good, message_id=6, timestamp_s=now_w + 0.1), wrong)
            await intruder.send(forged)
            tampered = bytearray(
                msg.encode(replace(good, message_id=7, timestamp_s=now_w + 0.2), KEYRING)
            )
            tampered[20] ^= 0x01
            await intruder.send(bytes(tampered))
            land = msg.Service(
                sender_id=0, message_id=1, timestamp_s=now_w, command=msg.Command.LAND
            )
            await intruder.send(msg.encode(land, wrong))  # forged LAND: ignored
            await asyncio.sleep(0.05)
            assert agent.mission.state is MissionState.FLYING
            await asyncio.sleep(PARAMS.ttl_s + 1.0)
            assert agent.table.get(7) is None  # expired
            await task
        return agent

    agent = run_virtual(scenario())
    counts = agent.verifier.counts
    assert counts["replay"] >= 1
    assert counts["bad_tag"] >= 3
    assert agent.mission.state is MissionState.DONE


@pytest.mark.parametrize("bad", ["max_speed_mps", "comm_period_s"])
def test_bad_behaviour_values_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match=bad):
        BehaviourParams(**{bad: -1.0})
