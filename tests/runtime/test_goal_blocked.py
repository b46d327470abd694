"""A goal that is never free: a UAV that never starts hovers on another's goal. Full
agents on simulated vehicles (``sim://``, the simulator's vehicle model), in virtual
time, over the in-memory radio."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Literal

from test_agent import KEYRING, ORIGIN, PARAMS, _wall

from swarm_agent.analysis.flight_report import write_flight_report
from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionState
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent, AgentResult
from swarm_agent.runtime.base_station import BASE_STATION_ID, BaseStation
from swarm_agent.runtime.config import AgentConfig, LogSettings, SafetyLimits
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.factory import open_vehicle

BLOCKED_S = 10.0
GOAL_1 = (30.0, 0.0)


async def _until(pred: Callable[[], bool], limit_s: float = 120.0, step_s: float = 0.1) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + limit_s
    while not pred():
        assert loop.time() < deadline, "condition not reached in time"
        await asyncio.sleep(step_s)


def _agent(
    uav_id: int,
    start: tuple[float, float],
    goal: tuple[float, float],
    medium: MemoryMedium,
    *,
    auto_start: bool,
    action: Literal["hold", "land"] = "hold",
    log_dir: Path | None = None,
) -> Agent:
    cfg = AgentConfig(
        uav_id=uav_id,
        origin=ORIGIN,
        goals_ne=(goal,),
        params=PARAMS,
        auto_start=auto_start,
        safety=replace(SafetyLimits(), goal_blocked_s=BLOCKED_S, goal_blocked_action=action),
        logging=LogSettings(dir=log_dir),
    )
    vehicle = open_vehicle(f"sim://?start={start[0]},{start[1]}&gps=ideal", ORIGIN, PARAMS)
    return Agent(cfg, vehicle, MemoryRadio(medium, uav_id), KEYRING, wall=_wall)


def test_a_uav_whose_goal_is_occupied_holds_then_goes_on_when_it_is_free(
    tmp_path: Path,
) -> None:
    medium = MemoryMedium()
    samples: list[tuple[float, tuple[float, float], float]] = []

    async def scenario() -> tuple[list[AgentResult], float, float]:
        # uav 2 hovers at its start, which is uav 1's goal, and never hears START.
        a1 = _agent(1, (0.0, 0.0), GOAL_1, medium, auto_start=True, log_dir=tmp_path)
        a2 = _agent(2, GOAL_1, (30.0, 60.0), medium, auto_start=False)
        base = BaseStation(MemoryRadio(medium, BASE_STATION_ID), KEYRING, wall=_wall)
        await base.radio.open()
        loop = asyncio.get_running_loop()
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(a.run()) for a in (a1, a2)]
            await _until(lambda: a1.goal_blocked_s is not None)
            blocked_at = loop.time()
            for _ in range(200):  # 20 s holding
                await asyncio.sleep(0.1)
                assert a1.telem is not None and a2.telem is not None
                p1, p2 = a1.telem.position_ned, a2.telem.position_ned
                samples.append((loop.time(), (p1[0], p1[1]), math.dist(p1[:2], p2[:2])))
            assert a1.mission.state is MissionState.FLYING
            # Now uav 2 is sent off; uav 1's goal becomes free.
            report = await base.command(msg.Command.START, target_id=2, timeout_s=5.0)
            assert report.ok, report
            await asyncio.wait(tasks)
        return [t.result() for t in tasks], blocked_at, a1.goal_blocked_s

    (r1, r2), blocked_at, first_blocked = run_virtual(scenario())
    # Held, not circled: once it had braked (3 s), it stayed within half a metre of one
    # point for the remaining 17 s (circling at 2 m/s covers 34 m in that time).
    settled = [p for t, p, _ in samples if t >= blocked_at + 3.0]
    assert max(math.dist(p, settled[0]) for p in settled) < 0.5
    assert min(d for _, _, d in samples) > PARAMS.safety_distance_m
    assert r1.goal_blocked_s == first_blocked
    assert r1.final_state is MissionState.DONE and r1.reached_goal  # went on once free
    assert r2.final_state is MissionState.DONE and r2.reached_goal
    records = [json.loads(x) for x in (tmp_path / "uav1.jsonl").read_text().splitlines()]
    blocked = [r for r in records if r["event"] == "goal_blocked"]
    assert len(blocked) == 1
    assert blocked[0]["blocker"] == 2 and blocked[0]["action"] == "hold"
    assert blocked[0]["occupied_s"] >= BLOCKED_S
    assert any(r["event"] == "goal_unblocked" for r in records)
    # `swarm-agent report` on the log says so too.
    m = write_flight_report(tmp_path, tmp_path / "report", figures=False).metrics
    assert list(m["goal_blocked"]) == ["1"] and m["goal_blocked"]["1"] > BLOCKED_S


def test_with_action_land_it_lands_instead_of_circling() -> None:
    medium = MemoryMedium()

    async def scenario() -> AgentResult:
        a1 = _agent(1, (0.0, 0.0), GOAL_1, medium, auto_start=True, action="land")
        a2 = _agent(2, GOAL_1, (30.0, 60.0), medium, auto_start=False)
        async with asyncio.TaskGroup() as tg:
            t1 = tg.create_task(a1.run())
            t2 = tg.create_task(a2.run())
            async with asyncio.timeout(150.0):
                r1 = await t1
            a2.request_shutdown("test over")
            await t2
        return r1

    r1 = run_virtual(scenario())
    assert r1.final_state is MissionState.DONE
    assert not r1.reached_goal
    assert r1.goal_blocked_s is not None
    assert r1.alarm_reason is None
