"""``swarm-agent run --profile`` on a vehicle URL with a fault option: the real verb, in
real time, flies its simulated UAV into the fault and reacts as documented."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from netutil import free_udp_port

from swarm_agent.cli import main

PROFILE = """
[uav]
id = 7

[vehicle]
url = "sim://?gps=ideal&fault=stale_telemetry:at_s=0,duration_s=1.5"

[radio]
url = "udp-broadcast://127.255.255.255:{port}"

[security]
key_file = "fleet.key"

[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[20.0, 0.0]]
auto_start = true

[behaviour]
max_speed_mps = 3.0
altitude_m = 1.0

[safety]
min_altitude_m = 0.5
geofence_radius_m = 500.0

[logging]
dir = "logs"
console = false
"""


def test_stale_telemetry_from_the_vehicle_url_alarms_and_lands(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["keygen", str(tmp_path / "fleet.key")]) == 0
    profile = tmp_path / "uav7.toml"
    profile.write_text(PROFILE.format(port=free_udp_port()))
    capsys.readouterr()
    assert main(["run", "--profile", str(profile), "--quiet"]) == 1  # not at its goal
    out = capsys.readouterr().out
    assert "uav 7: ALARM" in out and "alarm: telemetry stale" in out, out
    records = [json.loads(line) for line in (tmp_path / "logs" / "uav7.jsonl").open()]
    events = [r["event"] for r in records]
    assert events[-1] == "agent_stop" and "landed" in events
    flying = next(r["t"] for r in records if r.get("new") == "FLYING")
    alarm = next(r for r in records if r["event"] == "alarm")
    # at_s = 0 from the mission start, then telemetry_stale_s = 1 s without telemetry.
    assert 0.9 <= alarm["t"] - flying <= 1.4, alarm["t"] - flying
