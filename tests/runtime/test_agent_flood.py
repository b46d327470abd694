"""An agent in real time on a real UDP socket, flying a ``sim://`` vehicle, while a real
flooder process (tools/udp_flood.py, loopback, a few seconds) floods its port: the
planner tick and the setpoint stream stay on time, a genuine neighbour is still heard,
and the log does not grow with the flood."""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.udp import UdpBroadcastRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig, LogSettings
from swarm_agent.vehicles.factory import open_vehicle

ROOT = Path(__file__).resolve().parents[2]
FLOODER = ROOT / "tools" / "udp_flood.py"
LOOPBACK_BCAST = "127.255.255.255"
ORIGIN = Origin(50.685, 10.938, 510.0)
KEYRING = msg.Keyring({1: bytes(range(32))})
PARAMS = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0, safety_distance_m=5.0)
WINDOW_S = 4.0
AGENT_CPU, FLOOD_CPU = 0, 1

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
    reason="Linux sockets, two cores",
)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def start_flooder(port: int, seconds: float, kind: str) -> subprocess.Popen[str]:
    argv = [sys.executable, str(FLOODER), "--port", str(port), "--seconds", str(seconds)]
    return subprocess.Popen(
        [*argv, "--kind", kind],
        stdout=subprocess.PIPE,
        text=True,
        # On a real network the flooder's CPU is someone else's; here it would share
        # the agent's core, so each gets a core of its own (the kernel's delivery work
        # for loopback runs on the sender's).
        preexec_fn=lambda: os.sched_setaffinity(0, {FLOOD_CPU}),
    )


def p99(xs: list[float]) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, math.ceil(0.99 * len(s)) - 1)]


def intervals(ts: list[float], t0: float, t1: float) -> list[float]:
    w = [t for t in ts if t0 <= t <= t1]
    return [b - a for a, b in itertools.pairwise(w)]


async def _neighbour(port: int, stop: asyncio.Event, sent: list[float]) -> None:
    """A genuine UAV 9, 80 m away, broadcasting FLOCAM at 10 Hz."""
    radio = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    await radio.open()
    lat, lon, _ = ORIGIN.to_geodetic(80.0, 80.0, -10.0)
    last: float | None = None
    k = 0
    try:
        while not stop.is_set():
            last = msg.next_timestamp(last, time.time())
            k += 1
            f = msg.Flocam(9, k, last, lat, lon, ORIGIN.alt_amsl_m + 10.0, mission_state=2)
            await radio.send(msg.encode(f, KEYRING))
            sent.append(asyncio.get_running_loop().time())
            await asyncio.sleep(0.1)
    finally:
        await radio.close()


@pytest.mark.parametrize("kind", ["random", "header"])
async def test_tick_and_setpoints_on_time_under_a_flood(kind: str, tmp_path: Path) -> None:
    port = free_port()
    cfg = AgentConfig(
        uav_id=1,
        origin=ORIGIN,
        goals_ne=((150.0, 0.0),),  # far: it flies the whole test
        params=PARAMS,
        auto_start=True,
        logging=LogSettings(dir=tmp_path),
    )
    vehicle = open_vehicle("sim://?start=0,0&gps=ideal", ORIGIN, PARAMS)
    agent = Agent(cfg, vehicle, UdpBroadcastRadio(port, LOOPBACK_BCAST), KEYRING)
    loop = asyncio.get_running_loop()
    ticks: list[float] = []
    setpoints: list[float] = []
    plan, setpoint = agent._plan_once, vehicle.set_position_setpoint

    def timed_plan() -> None:
        ticks.append(loop.time())
        plan()

    async def timed_setpoint(p: Any, v: float, ff: Any = (0.0, 0.0)) -> None:
        setpoints.append(loop.time())
        await setpoint(p, v, ff)

    agent._plan_once = timed_plan  # type: ignore[method-assign]
    vehicle.set_position_setpoint = timed_setpoint  # type: ignore[method-assign]
    stop = asyncio.Event()
    sent: list[float] = []
    affinity = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {AGENT_CPU})
    run = asyncio.create_task(agent.run())
    neighbour = asyncio.create_task(_neighbour(port, stop, sent))
    try:
        async with asyncio.timeout(60):
            while agent.mission.state is not MissionState.FLYING or len(ticks) < 20:
                assert not run.done(), run
                await asyncio.sleep(0.1)
        t0 = loop.time()
        accepted0 = agent.counters.get("flocam", 0)
        await asyncio.sleep(WINDOW_S)  # unloaded
        t1 = loop.time()
        accepted1 = agent.counters.get("flocam", 0)
        log_before = (tmp_path / "uav1.jsonl").stat().st_size
        flood = start_flooder(port, WINDOW_S + 1, kind)
        await asyncio.sleep(0.5)  # the flood is under way
        t2 = loop.time()
        await asyncio.sleep(WINDOW_S)
        t3 = loop.time()
        accepted3 = agent.counters.get("flocam", 0)
        out, _ = await asyncio.to_thread(flood.communicate, None, 30)
        flooded = json.loads(out.strip().splitlines()[-1])
        await asyncio.sleep(1.2)  # the last summary
        assert agent.mission.state is MissionState.FLYING
        log_after = (tmp_path / "uav1.jsonl").stat().st_size
    finally:
        stop.set()
        agent.request_shutdown("test over")
        await asyncio.wait_for(run, 60)
        await neighbour
        os.sched_setaffinity(0, affinity)
    tick_a, tick_b = intervals(ticks, t0, t1), intervals(ticks, t2, t3)
    sp_a, sp_b = intervals(setpoints, t0, t1), intervals(setpoints, t2, t3)
    heard_a = (accepted1 - accepted0) / max(1, len([t for t in sent if t0 <= t <= t1]))
    heard_b = (accepted3 - accepted1) / max(1, len([t for t in sent if t1 < t <= t3]))
    growth = (log_after - log_before) / (t3 - t1 + 1.7)
    print(
        f"\n{kind} flood {flooded['rate_per_s']:.0f}/s: tick p99 {p99(tick_a) * 1e3:.1f} -> "
        f"{p99(tick_b) * 1e3:.1f} ms, setpoint p99 {p99(sp_a) * 1e3:.1f} -> "
        f"{p99(sp_b) * 1e3:.1f} ms, neighbour frames accepted {heard_a:.0%} -> {heard_b:.0%}, "
        f"log {growth / 1e3:.1f} kB/s, radio {agent.radio_stats()}"
    )
    assert flooded["sent"] > 50_000, flooded
    # As many ticks and setpoints as without the flood (the loops sleep a period after
    # their work, so on a loaded machine both run a little below their nominal rates).
    # The bounds leave room for a loaded CI machine (the noise of one window is tens of
    # ms); a loop starved by the flood misses whole periods, which they still catch.
    assert len(tick_b) >= 0.7 * len(tick_a) and len(tick_b) >= 0.6 * WINDOW_S * 10
    assert len(sp_b) >= 0.7 * len(sp_a) and len(sp_b) >= 0.6 * WINDOW_S * cfg.setpoint_hz
    assert p99(tick_b) <= max(2 * p99(tick_a), p99(tick_a) + 0.15)
    assert p99(sp_b) <= max(2 * p99(sp_a), p99(sp_a) + 0.15)
    assert growth < 1e6 / 60  # under 1 MB a minute, with the flood
    records = [json.loads(x) for x in (tmp_path / "uav1.jsonl").read_text().splitlines()]
    summaries = [r for r in records if r["event"] == "frames_rejected"]
    assert summaries, "the flood was not reported"
    times = [r["t"] for r in summaries]
    assert all(b - a >= 0.95 for a, b in itertools.pairwise(times))
    assert sum(r.get("kernel_dropped", 0) + r["refused"] for r in summaries) > 0
    if kind == "random":
        # Dropped in the kernel: the agent hears its neighbour as if nothing happened.
        assert heard_b >= 0.9
    else:
        assert any(r["rejected"].get("bad_tag", 0) > 0 for r in summaries)
        assert heard_b > 0.0
