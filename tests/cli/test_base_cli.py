"""``swarm-agent base`` as a real process on a real UDP port with nobody listening:
it keeps trying until the timeout, names the UAVs that did not confirm, exits 1."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import new_key, write_keyfile


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def _base(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    key = tmp_path / "fleet.key"
    write_keyfile(key, Keyring({1: new_key()}))
    url = f"udp-broadcast://127.255.255.255:{free_port()}"
    argv = [sys.executable, "-m", "swarm_agent", "base", "start", "--radio", url]
    return subprocess.run(
        [*argv, "--key", str(key), *extra], capture_output=True, text=True, timeout=60
    )


def test_expected_uavs_that_never_answer_are_named_and_the_exit_code_is_1(
    tmp_path: Path,
) -> None:
    proc = _base(tmp_path, "--expect", "2,5-6", "--timeout", "1.5", "--interval", "0.25")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    for uid in (2, 5, 6):
        assert f"uav {uid}: not heard (NOT confirmed)" in out
    assert "START NOT confirmed by uav 2, 5, 6 within 1.5 s" in out
    sent = int(out.split("sent START x")[1].split()[0])
    assert sent >= 6  # it kept trying, every 0.25 s


def test_nobody_heard_and_nobody_expected_is_not_a_success(tmp_path: Path) -> None:
    proc = _base(tmp_path, "--listen", "0.5")
    assert proc.returncode == 1
    assert "no UAV heard, none expected" in proc.stdout
