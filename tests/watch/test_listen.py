"""The listener over real UDP sockets: FLOCAMs into the view and the log, service
commands sent by someone else logged, forged frames counted and never shown, nothing
sent. And the bad-input errors of ``base watch`` and ``sim --web``."""

from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import pytest

from swarm_agent.cli import main
from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.radios.udp import UdpBroadcastRadio
from swarm_agent.runtime.keys import new_key, write_keyfile
from swarm_agent.watch.listen import WatchLog, listen, start_record
from swarm_agent.watch.view import SwarmView

ORIGIN = Origin(50.685, 10.938, 510.0)
REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


async def test_listener_hears_authentic_frames_only_and_sends_nothing(tmp_path: Path) -> None:
    port = free_port()
    fleet, other = msg.Keyring({1: new_key()}), msg.Keyring({1: new_key()})
    sender = UdpBroadcastRadio(port, "127.255.255.255")
    ear = UdpBroadcastRadio(port, "127.255.255.255")
    await sender.open()
    await ear.open()
    view = SwarmView(ORIGIN)
    log = WatchLog(tmp_path / "w.jsonl")
    log.write(start_record(view, time.time()))
    task = asyncio.create_task(listen(ear, fleet, view, wall=time.time, log=log))
    now = time.time()
    lat, lon, alt = ORIGIN.to_geodetic(5.0, -3.0, -10.0)
    for i in range(3):
        f = msg.Flocam(7, 100 + i, now + 0.01 * i, lat, lon, alt, mission_state=3)
        await sender.send(msg.encode(f, fleet))
    forged = msg.Flocam(8, 1, now, lat, lon, alt, mission_state=3)
    await sender.send(msg.encode(forged, other))
    await sender.send(msg.encode(msg.Service(0, 5, now, msg.Command.STOP, 7), fleet))
    deadline = time.monotonic() + 5
    done = lambda: view.accepted >= 3 and view.commands and view.rejected  # noqa: E731
    while not done() and time.monotonic() < deadline:  # noqa: ASYNC110 (polled)
        await asyncio.sleep(0.02)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    await ear.close()
    await sender.close()
    log.close()
    assert sorted(view.tracks) == [7]  # the forged uav 8 is not shown
    assert view.rejected == {"bad_tag": 1}
    assert ear.stats.frames_sent == 0
    (row,) = view.snapshot(time.time()).rows
    assert (row.north_m, row.east_m) == pytest.approx((5.0, -3.0), abs=0.02)
    assert row.state == "FLYING" and row.messages == 3
    assert view.commands[-1][1:] == ("STOP", 7)
    recs = [json.loads(x) for x in (tmp_path / "w.jsonl").read_text().splitlines()]
    assert [r["event"] for r in recs] == ["watch_start", "flocam", "flocam", "flocam", "service"]
    assert recs[1]["uav"] == 7 and recs[1]["ned"][:2] == pytest.approx([5.0, -3.0], abs=0.02)


@pytest.fixture
def key(tmp_path: Path) -> Path:
    p = tmp_path / "fleet.key"
    write_keyfile(p, msg.Keyring({1: new_key()}))
    return p


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--origin", "91,0,0"], "--origin '91,0,0': latitude"),
        (["--origin", "1,2"], "expected LAT,LON,ALT"),
        (["--web", "localhost"], "--web 'localhost': expected HOST:PORT"),
        (["--duration", "0"], "--duration must be > 0"),
        (["--safety-distance", "-1"], "--safety-distance must be a positive"),
        (["--origin", "1,2,3", "--profile", "x.toml"], "give --origin or --profile, not both"),
        (["--profile", "missing.toml"], "missing.toml"),
    ],
)
def test_base_watch_bad_input(
    key: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if "x.toml" in extra:
        extra = [e if e != "x.toml" else str(REPO / "profiles" / "uav1.toml") for e in extra]
    argv = ["base", "watch", "--radio", "udp-broadcast://127.255.255.255:9", "--key", str(key)]
    assert main(argv + extra) == 2
    assert message in capsys.readouterr().err


def test_base_watch_refuses_a_busy_web_port(key: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        argv = ["base", "watch", "--radio", f"udp-broadcast://127.255.255.255:{free_port()}"]
        rc = main([*argv, "--key", str(key), "--web", f"127.0.0.1:{port}", "--duration", "1"])
    assert rc == 2
    assert "cannot listen" in capsys.readouterr().err


def test_base_watch_runs_for_its_duration_and_logs(
    key: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "w.jsonl"
    argv = ["base", "watch", "--radio", f"udp-broadcast://127.255.255.255:{free_port()}"]
    t0 = time.monotonic()
    assert main([*argv, "--key", str(key), "--log", str(log), "--duration", "0.6"]) == 0
    assert 0.5 < time.monotonic() - t0 < 10
    assert "heard 0 UAV(s)" in capsys.readouterr().out
    events = [json.loads(x)["event"] for x in log.read_text().splitlines()]
    assert events == ["watch_start", "watch_stop"]


def test_sim_web_needs_realtime(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sim", str(REPO / "scenarios" / "ca2.toml"), "--out", str(tmp_path / "o")]
    assert main([*argv, "--web", "127.0.0.1:0"]) == 2
    assert "--web needs --realtime" in capsys.readouterr().err
