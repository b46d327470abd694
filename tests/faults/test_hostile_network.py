"""A hostile network, end to end: four ``swarm-agent run`` processes (the ca4 crossing on
``sim://`` vehicles, UDP broadcast on loopback) and ``swarm-agent base start`` while a
real flooder process (tools/udp_flood.py: random 66-byte datagrams flat out, loopback
only, a few seconds) floods their port — during START, or mid-flight. Every agent
starts and finishes, no pair comes under the safety distance, the base station sees
START confirmed by all four, and the logs stay small."""

from __future__ import annotations

import itertools
import json
import os
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import pytest

from swarm_agent.analysis.flight_report import write_flight_report
from swarm_agent.config.toml_out import dump_toml
from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import new_key, write_keyfile

ROOT = Path(__file__).resolve().parents[2]
FLOODER = ROOT / "tools" / "udp_flood.py"
BCAST = "127.255.255.255"
FLOOD_S = 6.0
#: Bytes a log may grow per minute at the default level (the issue's bound).
LOG_BYTES_PER_MIN = 1_000_000

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux sockets"),
]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def _profiles(tmp: Path, port: int) -> tuple[Path, list[Path], Path]:
    key = tmp / "fleet.key"
    write_keyfile(key, Keyring({1: new_key()}))
    logs = tmp / "logs"
    out = []
    for i in range(1, 5):
        doc: dict[str, Any] = tomllib.loads((ROOT / "profiles" / f"uav{i}.toml").read_text())
        doc["radio"]["url"] = f"udp-broadcast://{BCAST}:{port}"
        doc["security"]["key_file"] = str(key)
        doc["logging"]["dir"] = str(logs)
        doc["logging"]["console"] = False
        path = tmp / f"uav{i}.toml"
        path.write_text(dump_toml(doc), encoding="utf-8")
        out.append(path)
    return key, out, logs


def _states(log: Path) -> list[str]:
    if not log.exists():
        return []
    out = []
    for line in log.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if rec["event"] in ("state", "alarm"):
            out.append(rec["new"])
    return out


def _wait(pred: Any, limit_s: float, what: str) -> None:
    deadline = time.monotonic() + limit_s
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


def _flooder(port: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(FLOODER), "--port", str(port), "--seconds", str(FLOOD_S)],
        stdout=subprocess.PIPE,
        text=True,
    )


def _base_start(port: int, key: Path) -> subprocess.CompletedProcess[str]:
    argv = [sys.executable, "-m", "swarm_agent", "base", "start"]
    argv += ["--radio", f"udp-broadcast://{BCAST}:{port}", "--key", str(key)]
    argv += ["--expect", "1-4", "--timeout", "20"]
    return subprocess.run(argv, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("when", ["during_start", "mid_flight"])
def test_four_agents_fly_the_crossing_through_a_flood(when: str, tmp_path: Path) -> None:
    port = free_port()
    key, profiles, logs = _profiles(tmp_path, port)
    run = [sys.executable, "-m", "swarm_agent", "run", "--log-dir", str(logs), "--quiet"]
    agents = [
        subprocess.Popen(
            [*run, "--profile", str(p)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for p in profiles
    ]
    flood: subprocess.Popen[str] | None = None
    try:
        log_paths = [logs / f"uav{i}.jsonl" for i in range(1, 5)]
        _wait(lambda: all("AT_START" in _states(p) for p in log_paths), 90, "all four AT_START")
        t_start = time.monotonic()
        if when == "during_start":
            flood_t0 = time.monotonic()
            flood = _flooder(port)
            time.sleep(0.5)
        base = _base_start(port, key)
        if when == "mid_flight":
            time.sleep(3.0)
            flood_t0 = time.monotonic()
            flood = _flooder(port)
        assert flood is not None
        flood_out, _ = flood.communicate(timeout=60)
        flood_t1 = time.monotonic()  # the agents' log times are this same clock (Linux)
        flooded = json.loads(flood_out.strip().splitlines()[-1])
        for a in agents:
            a.wait(timeout=120)
        t_end = time.monotonic()
    finally:
        for proc in [*agents, *([flood] if flood else [])]:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    print(f"\n{when}: flood {flooded}; base station said:\n{base.stdout}")
    assert flooded["sent"] > 100_000, flooded  # a real flood
    assert base.returncode == 0, base.stdout + base.stderr
    assert "START confirmed by all 4 expected UAVs" in base.stdout
    for i in range(1, 5):
        assert f"uav {i}: AT_START -> FLYING (changed; confirmed" in base.stdout
    assert [a.returncode for a in agents] == [0, 0, 0, 0], [a.stderr for a in agents]

    report = write_flight_report(logs, tmp_path / "report", figures=False)
    m = report.metrics
    assert m["final_states"] == {str(i): "DONE" for i in range(1, 5)}, m["final_states"]
    assert all(u["reached_goal"] for u in m["uavs"]), m["uavs"]
    assert m["safety_violations"] == 0, m["violations"]
    assert m["min_distance_m"] > 5.0
    summaries = 0
    heard: list[tuple[int, int, int]] = []
    for path in log_paths:
        records = [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines()]
        span_min = (records[-1]["t"] - records[0]["t"]) / 60.0
        size = path.stat().st_size
        assert size <= LOG_BYTES_PER_MIN * max(span_min, 1.0), (path, size, span_min)
        rejected = [r for r in records if r["event"] == "frames_rejected"]
        summaries += len(rejected)
        times = [r["t"] for r in rejected]
        assert all(b - a >= 0.95 for a, b in itertools.pairwise(times))
        # One summary a second while the flood lasts (as the flooder process really ran,
        # which a loaded machine stretches), and they stop when it stops; the summaries
        # before it are the base station's repeated START refused as replays.
        during = [t for t in times if t >= flood_t0]
        assert len(during) <= (flood_t1 - flood_t0) + 3, (during, flood_t0, flood_t1)
        assert all(t <= flood_t1 + 5.0 for t in during), (during, flood_t1)
        stop = next(r for r in records if r["event"] == "agent_stop")
        assert stop["radio"]["kernel_dropped"] > 0  # the flood reached the socket
        expiries = sum(len(r["ids"]) for r in records if r["event"] == "neighbours_expired")
        heard.append((stop["radio"]["accepted"].get("flocam", 0), expiries, len(rejected)))
    assert summaries > 0, "no agent reported the flood"
    print(
        f"min distance {m['min_distance_m']:.2f} m, mission {t_end - t_start:.0f} s wall, "
        f"log sizes {[p.stat().st_size for p in log_paths]} B, {summaries} summaries, "
        f"(neighbour FLOCAMs accepted, expiries, summaries) per agent {heard}"
    )


def test_flooder_refuses_a_non_loopback_destination() -> None:
    proc = subprocess.run(
        [sys.executable, str(FLOODER), "--port", "47000", "--addr", "192.168.1.255"],
        capture_output=True,
        text=True,
        timeout=30,
        env={**os.environ},
    )
    assert proc.returncode == 2 and "loopback" in proc.stderr
