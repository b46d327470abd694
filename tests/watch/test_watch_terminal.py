"""``swarm-agent base watch`` in a pseudo-terminal (tmux), beside two real agents
(``swarm-agent run``, simulated vehicles, UDP broadcast on loopback) and a ``base
start`` sent from another process: the screen lists every UAV, refreshes at ≥ 2 Hz,
follows AT_START → FLYING, Ctrl-C quits cleanly, and the ``--log`` file reports."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.request
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from netutil import free_udp_port

from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import new_key, write_keyfile

TMUX = shutil.which("tmux")
pytestmark = pytest.mark.skipif(
    TMUX is None, reason="no tmux: apt-get install tmux (as .ci/run does) for the pty test"
)
SWARM_AGENT = [sys.executable, "-m", "swarm_agent"]

PROFILE = """
[uav]
id = {id}
[vehicle]
url = "sim://?start={start}"
[radio]
url = "udp-broadcast://127.255.255.255:{port}"
[security]
key_file = "fleet.key"
[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[{goal}]]
auto_start = false
[behaviour]
max_speed_mps = 2.0
altitude_m = 1.5
comm_period_s = 0.2
reaction_distance_m = 4.0
safety_distance_m = 2.0
[safety]
min_altitude_m = 0.5
geofence_radius_m = 500.0
[logging]
dir = "logs"
console = false
"""


class Tmux:
    """One tmux server of our own (its own socket), one session."""

    def __init__(self, cwd: Path, command: str) -> None:
        assert TMUX is not None
        self.sock = f"swarm-watch-{uuid.uuid4().hex[:8]}"
        self.base = [TMUX, "-L", self.sock]
        env = {k: v for k, v in os.environ.items() if k != "TMUX"}
        env["TERM"] = "xterm-256color"
        subprocess.run(
            [*self.base, "new-session", "-d", "-s", "w", "-x", "170", "-y", "40", command],
            cwd=cwd,
            check=True,
            env=env,
        )

    def screen(self) -> str:
        r = subprocess.run(
            [*self.base, "capture-pane", "-p", "-t", "w"], capture_output=True, text=True
        )
        return r.stdout

    def keys(self, *keys: str) -> None:
        subprocess.run([*self.base, "send-keys", "-t", "w", *keys], check=True)

    def wait(self, cond: Callable[[str], bool], timeout: float, what: str) -> str:
        deadline = time.monotonic() + timeout
        while True:
            s = self.screen()
            if cond(s):
                return s
            if time.monotonic() > deadline:
                raise AssertionError(f"{what} not on the screen after {timeout} s:\n{s}")
            time.sleep(0.1)

    def close(self) -> None:
        subprocess.run([*self.base, "kill-server"], capture_output=True)


def row(screen: str, uav: int) -> str | None:
    """The screen line of ``uav``: its id, its flock, its state, …"""
    for line in screen.splitlines():
        cells = line.split()
        if len(cells) > 3 and cells[0] == str(uav) and cells[2].isupper():
            return line
    return None


@pytest.fixture
def flight(tmp_path: Path) -> Iterator[tuple[Path, int, list[subprocess.Popen[bytes]]]]:
    write_keyfile(tmp_path / "fleet.key", Keyring({1: new_key()}))
    port = free_udp_port()
    for uid, start, goal in ((1, "0,-6", "0.0, 6.0"), (2, "1,6", "1.0, -6.0")):
        (tmp_path / f"uav{uid}.toml").write_text(
            PROFILE.format(id=uid, start=start, goal=goal, port=port)
        )
    agents = [
        subprocess.Popen(
            [*SWARM_AGENT, "run", "--profile", f"uav{i}.toml"],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for i in (1, 2)
    ]
    try:
        yield tmp_path, port, agents
    finally:
        for a in agents:
            if a.poll() is None:
                a.terminate()
        for a in agents:
            try:
                a.wait(20)
            except subprocess.TimeoutExpired:
                a.kill()


def test_watch_screen_lists_every_uav_updates_and_quits_on_ctrl_c(
    flight: tuple[Path, int, list[subprocess.Popen[bytes]]],
) -> None:
    cwd, port, agents = flight
    radio = f"udp-broadcast://127.255.255.255:{port}"
    cmd = " ".join(
        [
            *SWARM_AGENT,
            "base",
            "watch",
            "--radio",
            radio,
            "--key",
            "fleet.key",
            "--profile",
            "uav1.toml",
            "--log",
            "watch.jsonl",
            "--web",
            "127.0.0.1:0",
        ]
    )
    tmux = Tmux(cwd, f"{cmd}; echo WATCH-EXIT=$?; sleep 60")
    try:
        s = tmux.wait(
            lambda s: all(row(s, u) and "AT_START" in (row(s, u) or "") for u in (1, 2)),
            45,
            "both UAVs hovering (AT_START)",
        )
        assert "origin 50.685000, 10.938000" in s and "2 UAV(s)" in s
        # --web: the same view as JSON (the page's websocket pushes the same document).
        url = re.search(r"live page: (http://\S+)", s)
        assert url, s
        with urllib.request.urlopen(url.group(1) + "state.json", timeout=10) as resp:
            state = json.loads(resp.read())
        assert [r["id"] for r in state["rows"]] == [1, 2]
        assert all(r["state"] == "AT_START" for r in state["rows"])
        # Refresh: the screen (message ages, clock) changes at least twice a second.
        screens = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            screens.append(tmux.screen())
            time.sleep(0.05)
        assert len(set(screens)) >= 4, "fewer than 4 different screens in 2 s"

        # START from another terminal: the watcher keeps listening and sees it.
        r = subprocess.run(
            [*SWARM_AGENT, "base", "start", "--radio", radio, "--key", "fleet.key"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode == 0, r.stderr
        s = tmux.wait(
            lambda s: all("FLYING" in (row(s, u) or "") for u in (1, 2)), 20, "both FLYING"
        )
        assert "last command heard: START to all" in s
        north_before = row(s, 1)
        tmux.wait(lambda s: row(s, 1) != north_before, 5, "uav 1's row changing in flight")
        tmux.wait(lambda s: all("AT_GOAL" in (row(s, u) or "") for u in (1, 2)), 40, "both AT_GOAL")
        tmux.keys("C-c")
        s = tmux.wait(lambda s: "WATCH-EXIT=" in s, 10, "the watcher's exit")
        assert "WATCH-EXIT=0" in s and "heard 2 UAV(s)" in s
        assert "Traceback" not in s
    finally:
        tmux.close()
    for a in agents:
        a.wait(30)
    records = [json.loads(x) for x in (cwd / "watch.jsonl").read_text().splitlines()]
    assert records[0]["event"] == "watch_start" and records[-1]["event"] == "watch_stop"
    assert any(r["event"] == "service" and r["command"] == "START" for r in records)
    rep = subprocess.run(
        [*SWARM_AGENT, "report", "watch.jsonl", "--out", "ground", "--no-figures"],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rep.returncode == 0, rep.stderr
    m = json.loads((cwd / "ground" / "metrics.json").read_text())
    assert m["all_reached"] is True and m["source"] == "watch"
    assert (cwd / "ground" / "replay.html").is_file()
    assert {u["id"] for u in m["uavs"]} == {1, 2}
