"""Logs are never lost (issue 6): a SIGKILLed agent leaves its log whole up to its last
flush (≤ flush interval ago), with no torn last line; an ALARM reaches the file at once.

The first test runs a real ``swarm-agent run`` process (simulated vehicle, UDP
broadcast on loopback) and kills it in flight. asyncio's loop clock is
``time.monotonic()`` (CLOCK_MONOTONIC, system-wide), so the log's ``t`` and this
test's clock are the same clock and the kill instant is known in the agent's time.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from netutil import free_udp_port

from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Keyring
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig, LogSettings, SafetyLimits
from swarm_agent.runtime.keys import new_key, write_keyfile
from swarm_agent.runtime.logs import AgentLog, JsonlSink
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.factory import open_vehicle

SWARM_AGENT = [sys.executable, "-m", "swarm_agent"]
#: Guards against hanging, not timing requirements.
FLYING_WAIT_S = 30.0
#: How long the agent flies before the kill: past a flush or two.
FLY_BEFORE_KILL_S = 1.7
#: The sink flushes every 1 s; telemetry comes at 5 Hz; some slack for scheduling.
MAX_LOSS_S = 1.5

PROFILE = """
[uav]
id = 7

[vehicle]
url = "sim://?start=0,0"

[radio]
url = "udp-broadcast://127.255.255.255:{port}"

[security]
key_file = "fleet.key"

[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[200.0, 0.0]]
auto_start = true

[behaviour]
max_speed_mps = 3.0
altitude_m = 1.5

[safety]
min_altitude_m = 0.5
geofence_radius_m = 500.0

[logging]
dir = "logs"
console = false
"""


class Tail:
    """Reads whole lines appended to a file so far."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.buf = b""
        self.records: list[dict[str, Any]] = []
        self.pos = 0

    def poll(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("rb") as fh:
            fh.seek(self.pos)
            data = fh.read()
        self.pos += len(data)
        self.buf += data
        *lines, self.buf = self.buf.split(b"\n")
        self.records += [json.loads(line) for line in lines if line.strip()]


def test_sigkilled_agent_leaves_a_whole_log_up_to_its_last_second(tmp_path: Path) -> None:
    write_keyfile(tmp_path / "fleet.key", Keyring({1: new_key()}))
    profile = tmp_path / "uav7.toml"
    profile.write_text(PROFILE.format(port=free_udp_port()))
    log = tmp_path / "logs" / "uav7.jsonl"
    proc = subprocess.Popen(
        [*SWARM_AGENT, "run", "--profile", str(profile), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    tail = Tail(log)
    try:
        deadline = time.monotonic() + FLYING_WAIT_S
        flying_at: float | None = None
        while flying_at is None or time.monotonic() < flying_at + FLY_BEFORE_KILL_S:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, [r.get("new") for r in tail.records]
            tail.poll()
            if flying_at is None and any(r.get("new") == "FLYING" for r in tail.records):
                flying_at = time.monotonic()
            time.sleep(0.02)
        tail.poll()
        seen_t = max(r["t"] for r in tail.records)
        kill_t = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL

    data = log.read_bytes()
    assert data.endswith(b"\n"), f"torn last line: {data[-200:]!r}"
    records = [json.loads(line) for line in data.split(b"\n") if line]  # every line parses
    assert records[0]["event"] == "agent_start"
    assert not any(r["event"] == "agent_stop" for r in records)  # it really was killed
    last_t = max(r["t"] for r in records)
    assert last_t >= seen_t  # nothing that had reached the file was lost
    assert kill_t - last_t < MAX_LOSS_S, (kill_t, last_t)
    flying = [r for r in records if r["event"] == "telemetry" and r["state"] == "FLYING"]
    assert len(flying) >= 3


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_records_wait_for_the_flush_interval_then_arrive_whole(tmp_path: Path) -> None:
    clock = Clock()
    path = tmp_path / "uav1.jsonl"
    sink = JsonlSink(path, clock, flush_interval_s=1.0)
    sink.write({"event": "a", "t": clock.t})
    clock.t += 0.5
    sink.write({"event": "b", "t": clock.t})
    assert path.read_bytes() == b""  # not yet: at most one flush per second
    clock.t += 0.6
    sink.write({"event": "c", "t": clock.t, "text": "x" * 10_000})
    lines = path.read_bytes().split(b"\n")
    assert lines[-1] == b"" and [json.loads(x)["event"] for x in lines[:-1]] == ["a", "b", "c"]
    sink.close()
    sink.write({"event": "late"})  # after close: ignored, no error
    assert path.read_bytes().count(b"\n") == 3


def test_a_big_backlog_is_flushed_early_in_whole_lines(tmp_path: Path) -> None:
    clock = Clock()
    path = tmp_path / "uav1.jsonl"
    sink = JsonlSink(path, clock, flush_interval_s=3600.0)
    n = 0
    while not path.stat().st_size:
        sink.write({"event": "decision", "n": n, "pad": "y" * 997})
        n += 1
        assert n < 10_000
    data = path.read_bytes()
    assert data.endswith(b"\n")
    assert [json.loads(x)["n"] for x in data.split(b"\n")[:-1]] == list(range(n))
    sink.close()


@pytest.mark.parametrize("interval", [1.0, 3600.0])
def test_alarm_is_readable_from_another_handle_at_once(tmp_path: Path, interval: float) -> None:
    clock = Clock()
    path = tmp_path / "uav2.jsonl"
    log = AgentLog(
        2, lambda: "FLYING", clock, lambda: 1.7e9 + clock.t, JsonlSink(path, clock, interval)
    )
    log.info("agent_start", flock=0)
    log.debug("telemetry", ned=[1.0, 2.0, -3.0])
    # The agent logs the alarm and syncs in the same step (Agent.event).
    log.error("alarm", old="FLYING", new="ALARM", reason="geofence")
    log.sync()
    with path.open(encoding="utf-8") as other:
        records = [json.loads(line) for line in other]
    assert [r["event"] for r in records] == ["agent_start", "telemetry", "alarm"]
    assert records[-1]["reason"] == "geofence" and records[-1]["uav"] == 2
    log.close()


def test_an_agents_alarm_is_on_disk_before_the_next_flush_is_due(tmp_path: Path) -> None:
    """A real agent (virtual time) leaves its geofence: the alarm record can be read
    from another handle at once, although the flush interval is an hour."""
    origin = Origin(50.685, 10.938, 510.0)
    params = BehaviourParams(max_speed_mps=2.0, altitude_m=3.0)
    cfg = AgentConfig(
        uav_id=3,
        origin=origin,
        goals_ne=((60.0, 0.0),),
        params=params,
        auto_start=True,
        safety=SafetyLimits(geofence_radius_m=5.0),
        logging=LogSettings(dir=tmp_path, flush_interval_s=3600.0),
    )
    vehicle = open_vehicle("sim://?start=0,0&gps=ideal", origin, params)
    radio = MemoryRadio(MemoryMedium(), 3)
    agent = Agent(cfg, vehicle, radio, Keyring({1: bytes(range(32))}), wall=lambda: 1.8e9)
    path = tmp_path / "uav3.jsonl"

    async def scenario() -> list[dict[str, Any]]:
        run = asyncio.create_task(agent.run())
        while agent.mission.state is not MissionState.ALARM:
            assert not run.done()
            await asyncio.sleep(0.01)
        with path.open(encoding="utf-8") as other:  # the agent is still running
            seen = [json.loads(line) for line in other]
        assert not run.done()
        await run
        return seen

    seen = run_virtual(scenario())
    alarm = [r for r in seen if r["event"] == "alarm"]
    assert len(alarm) == 1 and "geofence" in alarm[0]["reason"], [r["event"] for r in seen]
    assert seen[0]["event"] == "agent_start"
