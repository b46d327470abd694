"""The fleet operations against a real OpenSSH server on loopback.

The host's "swarm-agent" here is a small stand-in script (the real agent flies in
test_fleet_netns.py): it answers ``--version`` and, for ``run``, writes JSON-lines
records like the agent's and waits for SIGTERM, so start/status/stop/collect are
tested on real processes, real ssh sessions and real files.
"""

from __future__ import annotations

import asyncio
import os
import shutil
import signal
import stat
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
from sshlab import Loopback

from swarm_agent import __version__
from swarm_agent.config.profile import load_profile
from swarm_agent.core.messages import Keyring
from swarm_agent.fleet.config import Fleet, load_fleet
from swarm_agent.fleet.ops import Context, HostResult, run_operation
from swarm_agent.runtime.keys import new_key, write_keyfile

FAKE_AGENT = """#!{python}
import json, os, signal, sys, time, tomllib
if sys.argv[1:] == ["--version"]:
    print("swarm-agent {version}")
    sys.exit(0)
args = sys.argv[1:]
profile = tomllib.load(open(args[args.index("--profile") + 1], "rb"))
uid = profile["uav"]["id"]
path = os.path.join(args[args.index("--log-dir") + 1], "uav%d.jsonl" % uid)
state = "AT_START"
def rec(event, **fields):
    with open(path, "a") as f:
        r = dict(event=event, level="info", uav=uid, state=state, t=0.0, ts=time.time())
        r.update(fields)
        f.write(json.dumps(r, separators=(",", ":")) + "\\n")
def stop(signum, frame):
    global state
    state = "DONE"
    rec("state", old="AT_START", new="DONE")
    rec("agent_stop", final_state="DONE", alarm_reason=None,
        radio=dict(frames_sent=5, frames_received=7))
    sys.exit(0)
signal.signal(signal.SIGTERM, signal.SIG_IGN if {stubborn} else stop)
rec("state", old="PREPARING", new="AT_START")
print("started", flush=True)
while True:
    time.sleep(0.05)
"""

PROFILE = """
[uav]
id = {uav_id}

[vehicle]
url = "sim://?start={uav_id},0"

[radio]
url = "udp-broadcast://127.255.255.255:47000"

[security]
key_file = "{key_file}"

[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[10.0, 0.0]]

[logging]
dir = "somewhere/else"
"""


def fake_agent(path: Path, *, stubborn: bool = False) -> Path:
    path.write_text(
        FAKE_AGENT.format(python=sys.executable, version=__version__, stubborn=stubborn)
    )
    path.chmod(0o755)
    return path


def write_fleet(
    lab: Loopback,
    d: Path,
    hosts: list[dict[str, object]],
    *,
    agent: Path,
    known_hosts: str | None = None,
    stop_timeout_s: float = 5.0,
) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    key = d / "keys" / "fleet.key"
    key.parent.mkdir(exist_ok=True)
    write_keyfile(key, _keyring())
    lines = [
        "[fleet]",
        'key_file = "keys/fleet.key"',
        f'ssh_key = "{lab.keys.client_key}"',
        'user = "root"',
        f"port = {lab.port}",
        f'swarm_agent = "{agent}"',
        f"stop_timeout_s = {stop_timeout_s}",
        "connect_timeout_s = 5",
        known_hosts if known_hosts is not None else f'known_hosts = "{lab.known_hosts}"',
    ]
    for h in hosts:
        uav_id = h.pop("uav_id")
        profile = d / f"uav{uav_id}.toml"
        profile.write_text(PROFILE.format(uav_id=uav_id, key_file="keys/fleet.key"))
        lines += ["", "[[host]]", f'profile = "{profile.name}"', 'address = "127.0.0.1"']
        lines += [f"{k} = {_toml(v)}" for k, v in h.items()]
    path = d / "fleet.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml(v: object) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(v)


def _keyring() -> Keyring:
    return Keyring({1: new_key()})


def run_op(name: str, fleet: Fleet, out: Path | None = None) -> dict[str, HostResult]:
    ctx = Context(fleet=fleet, out=out, local_version=__version__)
    results = asyncio.run(run_operation(name, fleet.hosts, ctx))
    return {r.host: r for r in results}


def assert_ok(res: dict[str, HostResult]) -> None:
    failed = {name: r.error for name, r in res.items() if not r.ok}
    assert not failed, failed


def gone(pid: int) -> bool:
    """The process has exited (a zombie not yet reaped by init counts as exited)."""
    try:
        stat_line = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat_line.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def _end_agents(d: Path) -> None:
    for pidfile in d.rglob("agent.pid"):
        try:
            os.kill(int(pidfile.read_text()), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass


@pytest.fixture
def workdirs(tmp_path: Path) -> Iterator[Path]:
    """A folder for the hosts' working directories; agents left running are ended."""
    d = tmp_path / "hosts"
    d.mkdir()
    yield d
    _end_agents(d)


@pytest.fixture
def home_workdir() -> Iterator[str]:
    """A ``~/`` working directory in the (root) login user's home, removed afterwards."""
    name = f".swarm-agent-fleet-test-{os.getpid()}"
    path = Path(os.path.expanduser("~root")) / name
    yield f"~/{name}"
    if path.exists():
        _end_agents(path)
        shutil.rmtree(path)


def test_check_reports_versions_clock_and_unreachable_hosts(
    loopback_sshd: Loopback, tmp_path: Path, workdirs: Path
) -> None:
    agent = fake_agent(tmp_path / "swarm-agent")
    fleet = load_fleet(
        write_fleet(
            loopback_sshd,
            tmp_path / "f",
            [
                {"name": "good", "uav_id": 1, "workdir": str(workdirs / "a")},
                {"name": "refused", "uav_id": 2, "port": 1, "workdir": str(workdirs / "b")},
            ],
            agent=agent,
        )
    )
    res = run_op("check", fleet)
    good = res["good"]
    assert good.ok, good.error
    assert good.data["swarm_agent"] == __version__
    py = sys.version_info
    assert good.data["python"] == f"{py.major}.{py.minor}.{py.micro}"
    assert abs(good.data["clock_offset_s"]) < 0.5  # the same machine
    assert good.data["deployed"] is False and good.data["running"] is False
    assert not res["refused"].ok
    assert res["refused"].error == "connection refused"


def test_deploy_start_status_stop_collect(
    loopback_sshd: Loopback, tmp_path: Path, workdirs: Path, home_workdir: str
) -> None:
    agent = fake_agent(tmp_path / "swarm-agent")
    fleet = load_fleet(
        write_fleet(
            loopback_sshd,
            tmp_path / "f",
            [
                {"name": "uav1", "uav_id": 1, "workdir": str(workdirs / "one")},
                # A working directory a careless shell command would trip over.
                {"name": "uav2", "uav_id": 2, "workdir": str(workdirs / "it's $(touch pwned) x")},
                {"name": "uav3", "uav_id": 3, "workdir": home_workdir},
            ],
            agent=agent,
        )
    )
    res = run_op("start", fleet)
    assert not res["uav1"].ok and "run fleet deploy first" in res["uav1"].error

    res = run_op("deploy", fleet)
    assert_ok(res)
    for h in fleet.hosts:
        wd = Path(os.path.expanduser(h.workdir.replace("~", "~root", 1)))
        key = wd / "fleet.key"
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
        assert key.read_bytes() == fleet.key_bytes
        deployed = tomllib.loads((wd / "profile.toml").read_text())
        assert deployed["security"]["key_file"] == "fleet.key"
        assert deployed["logging"]["dir"] == "logs"
        assert load_profile(wd / "profile.toml").id == h.uav_id
    assert not list(workdirs.rglob("pwned")) and not Path("pwned").exists()

    res = run_op("start", fleet)
    assert_ok(res)
    pids = {name: r.data["pid"] for name, r in res.items()}
    again = run_op("start", fleet)  # the agents outlived the ssh sessions
    assert not again["uav1"].ok and "already running" in again["uav1"].error

    res = run_op("status", fleet)
    assert res["uav1"].ok, res["uav1"].error
    assert res["uav1"].data["process"] == "running"
    assert res["uav1"].data["pid"] == pids["uav1"]
    assert res["uav2"].data["state"] == "AT_START"

    res = run_op("stop", fleet)
    assert all(r.ok and r.data["result"] == "stopped" for r in res.values()), res
    assert all(gone(pid) for pid in pids.values())
    res = run_op("status", fleet)
    assert res["uav2"].data["process"] == "exited"
    assert res["uav2"].data["final_state"] == "DONE"
    assert res["uav2"].data["frames_received"] == 7
    assert res["uav2"].ok
    assert run_op("stop", fleet)["uav1"].data["result"] == "not running"

    out = tmp_path / "collected"
    res = run_op("collect", fleet, out)
    assert_ok(res)
    assert (out / "uav1" / "uav1.jsonl").is_file()
    assert (out / "uav2" / "console.log").read_text().strip() == "started"
    manifest = (out / "fleet.json").read_text()
    assert '"log": "uav2/uav2.jsonl"' in manifest

    # A second start moves the first run's logs aside.
    res = run_op("start", fleet)
    assert res["uav1"].ok
    assert len(list(Path(fleet.hosts[0].workdir).glob("logs.*"))) == 1
    assert run_op("stop", fleet)["uav1"].ok


def test_stop_kills_an_agent_that_ignores_sigterm(
    loopback_sshd: Loopback, tmp_path: Path, workdirs: Path
) -> None:
    agent = fake_agent(tmp_path / "swarm-agent", stubborn=True)
    fleet = load_fleet(
        write_fleet(
            loopback_sshd,
            tmp_path / "f",
            [{"name": "uav1", "uav_id": 1, "workdir": str(workdirs / "one")}],
            agent=agent,
            stop_timeout_s=0.4,
        )
    )
    assert run_op("deploy", fleet)["uav1"].ok
    pid = run_op("start", fleet)["uav1"].data["pid"]
    res = run_op("stop", fleet)["uav1"]
    assert not res.ok and res.data["result"] == "killed"
    assert "killed" in res.error
    assert gone(pid)


def test_unknown_host_key_is_refused_unless_checking_is_off(
    loopback_sshd: Loopback, tmp_path: Path, workdirs: Path
) -> None:
    agent = fake_agent(tmp_path / "swarm-agent")
    other = tmp_path / "other_known_hosts"
    other.write_text(
        f"[127.0.0.1]:{loopback_sshd.port} ssh-ed25519 "
        "AAAAC3NzaC1lZDI1NTE5AAAAIOoH0p3XEzpqy3Ew4v6JWPzzKlVZyp8bY7gk6bq0TbHr\n"
    )
    hosts: list[dict[str, object]] = [
        {"name": "uav1", "uav_id": 1, "workdir": str(workdirs / "one")}
    ]
    fleet = load_fleet(
        write_fleet(
            loopback_sshd,
            tmp_path / "a",
            [dict(h) for h in hosts],
            agent=agent,
            known_hosts=f'known_hosts = "{other}"',
        )
    )
    res = run_op("check", fleet)["uav1"]
    assert not res.ok and "host key" in res.error
    fleet = load_fleet(
        write_fleet(
            loopback_sshd,
            tmp_path / "b",
            [dict(h) for h in hosts],
            agent=agent,
            known_hosts="known_hosts = false",
        )
    )
    assert run_op("check", fleet)["uav1"].ok


def test_cli_table_and_exit_codes(loopback_sshd: Loopback, tmp_path: Path, workdirs: Path) -> None:
    agent = fake_agent(tmp_path / "swarm-agent")
    path = write_fleet(
        loopback_sshd,
        tmp_path / "f",
        [
            {"name": "uav1", "uav_id": 1, "workdir": str(workdirs / "one")},
            {"name": "down", "uav_id": 2, "port": 1, "workdir": str(workdirs / "two")},
        ],
        agent=agent,
    )
    exe = str(Path(sys.executable).with_name("swarm-agent"))

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [exe, "fleet", *args], capture_output=True, text=True, timeout=60, check=False
        )

    r = cli("deploy", str(path))
    assert r.returncode == 1, r.stderr
    assert "uav1" in r.stdout and "down" in r.stdout and "connection refused" in r.stdout
    assert "1 of 2 hosts ok" in r.stdout
    r = cli("deploy", str(path), "--hosts", "uav1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "down" not in r.stdout
    r = cli("status", str(path), "--hosts", "nope")
    assert r.returncode == 2 and "no host named 'nope'" in r.stderr
    r = cli("collect", str(path))
    assert r.returncode == 2 and "--out" in r.stderr
