"""The fleet launcher end to end: three UAV hosts in network namespaces, each with its
own sshd, real agents flying simulated vehicles and talking UDP broadcast across the
bridge; ``swarm-agent fleet`` runs in a base-station namespace.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from sshlab import BROADCAST, Lab

from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import new_key, write_keyfile

pytestmark = pytest.mark.netns

SWARM_AGENT = str(Path(sys.executable).with_name("swarm-agent"))
MISSION_WAIT_S = 45.0  # a guard against hanging, not a timing requirement

PROFILE = """
[uav]
id = {uav_id}

[vehicle]
url = "sim://?start=0,{east}"

[radio]
url = "udp-broadcast://{broadcast}:47000?iface={address}"

[security]
key_file = "fleet.key"

[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[8.0, {east}]]
auto_start = {auto_start}

[behaviour]
max_speed_mps = 3.0
altitude_m = 3.0
comm_period_s = 0.2

[safety]
min_altitude_m = 1.0
"""


def write_fleet(lab: Lab, d: Path, *, auto_start: bool, extra_hosts: str = "") -> Path:
    d.mkdir(parents=True, exist_ok=True)
    key = d / "fleet.key"
    if not key.exists():
        write_keyfile(key, Keyring({1: new_key()}))
    lines = [
        "[fleet]",
        'key_file = "fleet.key"',
        f'ssh_key = "{lab.keys.client_key}"',
        f'known_hosts = "{lab.known_hosts}"',
        'user = "root"',
        f'swarm_agent = "{SWARM_AGENT}"',
        "connect_timeout_s = 5",
        "stop_timeout_s = 20",
    ]
    for i, h in enumerate(lab.hosts):
        profile = d / f"{h.name}.toml"
        profile.write_text(
            PROFILE.format(
                uav_id=i + 1,
                east=20.0 * (i - 1),  # 20 m apart: parallel paths, no avoidance needed
                broadcast=BROADCAST,
                address=h.address,
                auto_start="true" if auto_start else "false",
            )
        )
        lines += [
            "",
            "[[host]]",
            f'name = "{h.name}"',
            f'address = "{h.address}"',
            f'profile = "{profile.name}"',
            f'workdir = "{h.dir / "work"}"',
        ]
    path = d / "fleet.toml"
    path.write_text("\n".join(lines) + "\n" + extra_hosts)
    return path


def fleet(lab: Lab, *args: str) -> tuple[int, list[dict[str, Any]]]:
    r = lab.in_ctl(SWARM_AGENT, "fleet", *args, "--json")
    assert r.returncode in (0, 1), r.stdout + r.stderr
    return r.returncode, json.loads(r.stdout)


def by_host(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["host"]: r for r in results}


def wait_for(lab: Lab, path: Path, hosts: str, done: Any) -> dict[str, dict[str, Any]]:
    deadline = time.monotonic() + MISSION_WAIT_S
    while True:
        _, results = fleet(lab, "status", str(path), "--hosts", hosts)
        res = by_host(results)
        if all(done(r) for r in res.values()):
            return res
        assert time.monotonic() < deadline, f"agents did not get there: {res}"
        time.sleep(0.5)


def read_log(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_fly_a_fleet_over_ssh(netns_lab: Lab, tmp_path: Path) -> None:
    lab = netns_lab
    names = ",".join(h.name for h in lab.hosts)
    path = write_fleet(lab, tmp_path / "fleet", auto_start=True)
    rc, results = fleet(lab, "check", str(path))
    assert rc == 0, results
    for r in results:
        assert r["deployed"] is False and r["running"] is False
        assert abs(r["clock_offset_s"]) < 0.5  # one machine
        assert r["hostname"]

    rc, results = fleet(lab, "deploy", str(path))
    assert rc == 0, results
    assert all(r["key_mode"] == 0o600 for r in results)

    rc, results = fleet(lab, "start", str(path))
    assert rc == 0, results

    # DONE is logged before the agent closes its links and exits: wait for both.
    res = wait_for(
        lab, path, names, lambda r: r["final_state"] == "DONE" and r["process"] == "exited"
    )
    assert all(r["ok"] for r in res.values()), res
    # Every agent heard the others across the bridge.
    assert all(r["frames_received"] > 0 for r in res.values()), res

    out = tmp_path / "collected"
    rc, results = fleet(lab, "collect", str(path), "--out", str(out))
    assert rc == 0, results
    radio: dict[int, dict[str, Any]] = {}
    for i, h in enumerate(lab.hosts):
        records = read_log(out / h.name / f"uav{i + 1}.jsonl")
        states = [r["new"] for r in records if r["event"] == "state"]
        assert states[-1] == "DONE", states
        stop = [r for r in records if r["event"] == "agent_stop"][-1]
        assert stop["final_state"] == "DONE"
        radio[i + 1] = stop["radio"]
        assert "DONE" in (out / h.name / "console.log").read_text()
    for uav, r in radio.items():
        assert sum(r["rejected"].values()) == 0, r
        # More authenticated FLOCAMs than any one other UAV sent: it heard both.
        most_one_sent = max(o["frames_sent"] for u, o in radio.items() if u != uav)
        assert r["accepted"]["flocam"] > most_one_sent, (uav, r)
    manifest = json.loads((out / "fleet.json").read_text())
    assert [h["uav"] for h in manifest["hosts"]] == [1, 2, 3]
    assert all(abs(h["clock_offset_s"]) < 0.5 for h in manifest["hosts"]), manifest

    # The collected folder makes a flight report: the simulator's outputs from the logs.
    rep = subprocess.run(
        [SWARM_AGENT, "report", str(out)], capture_output=True, text=True, timeout=60
    )
    assert rep.returncode == 0, rep.stdout + rep.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert [u["id"] for u in metrics["uavs"]] == [1, 2, 3]
    assert metrics["all_reached"] is True
    assert metrics["final_states"] == {"1": "DONE", "2": "DONE", "3": "DONE"}
    # Parallel paths 20 m apart (GPS-based telemetry: allow some noise).
    assert 17.0 < metrics["min_distance_m"] < 23.0, metrics
    for name in ("trajectory.csv", "trajectories.png", "speed.png", "distance.png"):
        assert (out / name).stat().st_size > 0

    rc, results = fleet(lab, "stop", str(path))
    assert rc == 0 and all(r["result"] == "not running" for r in results), results


def test_stop_lands_a_waiting_agent_and_unreachable_hosts_fail_alone(
    netns_lab: Lab, tmp_path: Path
) -> None:
    lab = netns_lab
    first = lab.hosts[0]
    down = (
        '\n[[host]]\nname = "down"\n'
        f'address = "{first.address}"\nport = 2222\nprofile = "down.toml"\n'
        f'workdir = "{tmp_path / "down"}"\n'
    )
    path = write_fleet(lab, tmp_path / "hold", auto_start=False, extra_hosts=down)
    (tmp_path / "hold" / "down.toml").write_text(
        (tmp_path / "hold" / "uav1.toml").read_text().replace("id = 1", "id = 9")
    )
    rc, results = fleet(lab, "deploy", str(path), "--hosts", f"{first.name},down")
    assert rc == 1
    res = by_host(results)
    assert res[first.name]["ok"] and not res["down"]["ok"]
    assert res["down"]["error"] == "connection refused"

    rc, _ = fleet(lab, "start", str(path), "--hosts", first.name)
    assert rc == 0
    # Without auto_start the agent takes off and hovers at the start, waiting for START.
    wait_for(lab, path, first.name, lambda r: r["state"] == "AT_START")
    rc, results = fleet(lab, "stop", str(path), "--hosts", first.name)
    assert rc == 0 and results[0]["result"] == "stopped", results
    rc, results = fleet(lab, "status", str(path), "--hosts", first.name)
    assert results[0]["process"] == "exited"
    assert results[0]["final_state"] is not None

    out = tmp_path / "collected"
    fleet(lab, "collect", str(path), "--hosts", first.name, "--out", str(out))
    records = read_log(out / first.name / "uav1.jsonl")
    assert any(r["event"] == "shutdown" for r in records)
    assert any(r["event"] == "landed" or r.get("new") == "DONE" for r in records), [
        r.get("new") for r in records if r["event"] == "state"
    ]
