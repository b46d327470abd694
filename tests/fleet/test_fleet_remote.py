"""The remote scripts: quoting (run under a real shell, as sshd would run them), and
parsing of what they print. No ssh here; test_fleet_ssh.py runs them over ssh."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from swarm_agent.fleet import remote
from swarm_agent.fleet.config import Host

HOSTILE = 'it\'s $(touch pwned) `touch pwned2` "q" $HOME ; x'


def host(workdir: str, command: tuple[str, ...] = ("swarm-agent",), **kw: object) -> Host:
    base = Host(
        name="uav1",
        address="10.0.0.1",
        port=22,
        user=None,
        ssh_key=None,
        known_hosts=None,
        workdir=workdir,
        command=command,
        profile_path=Path("p.toml"),
        profile_text="",
        uav_id=7,
        connect_timeout_s=5.0,
        stop_timeout_s=2.0,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


def login_shell(script: str, cwd: Path, home: Path) -> subprocess.CompletedProcess[str]:
    """Run a remote script the way sshd does: the login shell gets ``-c COMMANDLINE``."""
    env = {"HOME": str(home), "PATH": os.environ.get("PATH", "/usr/bin:/bin")}
    return subprocess.run(
        ["bash", "-c", remote.wrap(script)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )


def test_shell_dir_quotes_everything_but_home() -> None:
    assert remote.shell_dir("/opt/swarm") == "/opt/swarm"
    assert remote.shell_dir("/a b/c") == "'/a b/c'"
    assert remote.shell_dir("~") == '"$HOME"'
    assert remote.shell_dir("~/x y/") == "\"$HOME\"/'x y'"
    assert remote.sftp_dir("~/x y/") == "x y"
    assert remote.sftp_dir("~") == "."
    assert remote.sftp_dir("/opt/swarm") == "/opt/swarm"


@pytest.mark.parametrize("tilde", [False, True])
def test_hostile_workdir_and_command_stay_data(tmp_path: Path, tilde: bool) -> None:
    home = tmp_path / "home"
    home.mkdir()
    workdir = f"~/{HOSTILE}" if tilde else str(tmp_path / HOSTILE)
    real_dir = home / HOSTILE if tilde else tmp_path / HOSTILE
    agent = tmp_path / "my agent $(touch pwned3)"
    agent.write_text(
        f"#!{sys.executable}\n"
        "import sys, time, os\n"
        "if sys.argv[1:] == ['--version']: print('swarm-agent 9.9'); sys.exit(0)\n"
        "open(os.path.join('logs', 'uav7.jsonl'), 'w').write('{}\\n')\n"
        "time.sleep(30)\n"
    )
    agent.chmod(0o755)
    h = host(workdir, (str(agent),))

    r = login_shell(remote.mkdir_script(h), tmp_path, home)
    assert r.returncode == 0 and "ok=yes" in r.stdout, r.stderr
    assert real_dir.is_dir()
    (real_dir / "profile.toml").write_text("")
    (real_dir / "fleet.key").write_text("")

    r = login_shell(remote.check_script(h), tmp_path, home)
    values = remote.parse_lines(r.stdout)
    assert remote.first(values, "agent") == "swarm-agent 9.9", r.stdout + r.stderr
    py = sys.version_info
    assert remote.first(values, "python") == f"{py.major}.{py.minor}.{py.micro}"
    assert remote.first(values, "deployed") == "yes"

    r = login_shell(remote.start_script(h), tmp_path, home)
    pid = remote.first(remote.parse_lines(r.stdout), "pid")
    assert pid.isdigit(), r.stdout + r.stderr
    try:
        status = remote.parse_status(login_shell(remote.status_script(h), tmp_path, home).stdout)
        assert status.process == "running" and status.pid == int(pid)
    finally:
        r = login_shell(remote.stop_script(h), tmp_path, home)
    assert "result=stopped" in r.stdout, r.stdout + r.stderr
    leaked = [p for p in tmp_path.rglob("pwned*")] + list(Path.cwd().glob("pwned*"))
    assert not leaked


def test_start_refuses_an_undeployed_dir_and_reports_an_agent_that_dies(tmp_path: Path) -> None:
    agent = tmp_path / "agent"
    agent.write_text("#!/bin/sh\necho 'profile.toml: uav.id: is required' >&2\nexit 2\n")
    agent.chmod(0o755)
    wd = tmp_path / "wd"
    h = host(str(wd), (str(agent),))
    r = login_shell(remote.start_script(h), tmp_path, tmp_path)
    assert "error=no working directory" in r.stdout
    wd.mkdir()
    r = login_shell(remote.start_script(h), tmp_path, tmp_path)
    assert "error=not deployed" in r.stdout
    (wd / "profile.toml").write_text("")
    (wd / "fleet.key").write_text("")
    r = login_shell(remote.start_script(h), tmp_path, tmp_path)
    values = remote.parse_lines(r.stdout)
    assert values["error"] == ["the agent exited at once:"]
    assert values["console"] == ["profile.toml: uav.id: is required"]
    assert r.returncode == 3


def test_stop_does_not_kill_a_stranger_with_a_stale_pid(tmp_path: Path) -> None:
    """After a reboot agent.pid may name an unrelated process: stop leaves it alone."""
    wd = tmp_path / "wd"
    wd.mkdir()
    stranger = subprocess.Popen(["sleep", "30"])
    try:
        (wd / "agent.pid").write_text(f"{stranger.pid}\n")
        r = login_shell(remote.stop_script(host(str(wd))), tmp_path, tmp_path)
        assert "result=not running" in r.stdout
        assert stranger.poll() is None
    finally:
        stranger.kill()
        stranger.wait()


def _rec(event: str, state: str, ts: float, **fields: object) -> str:
    r = {"event": event, "level": "info", "uav": 7, "state": state, "t": 1.0, "ts": ts}
    r.update(fields)
    return json.dumps(r, separators=(",", ":"))


def test_parse_status_of_a_running_agent() -> None:
    out = "\n".join(
        [
            "process=running 4242",
            "now=1000.5",
            "last=" + _rec("telemetry", "FLYING", 999.0),
            "last=" + _rec("telemetry", "FLYING", 1000.0),
            'last={"event":"telem',  # cut by a flush in progress
        ]
    )
    st = remote.parse_status(out)
    assert (st.process, st.pid, st.state) == ("running", 4242, "FLYING")
    assert st.log_age_s == pytest.approx(0.5)
    assert st.final_state is None and not st.failed


def test_parse_status_of_finished_and_failed_agents() -> None:
    stop = _rec(
        "agent_stop",
        "DONE",
        5.0,
        final_state="DONE",
        alarm_reason=None,
        radio={"frames_sent": 3, "frames_received": 9},
    )
    st = remote.parse_status(f"process=exited 1\nnow=6\nlast={stop}\nstop={stop}\n")
    assert (st.final_state, st.frames_received, st.frames_sent) == ("DONE", 9, 3)
    assert not st.failed
    alarm = _rec("alarm", "ALARM", 5.0, new="ALARM", reason="telemetry stale")
    st = remote.parse_status(f"process=running 1\nnow=6\nlast={alarm}\nalarm={alarm}\n")
    assert st.failed and st.alarm_reason == "telemetry stale"
    st = remote.parse_status("process=exited 12\n")  # died before writing a log
    assert st.failed and st.state is None
    st = remote.parse_status("process=none\n")
    assert st.process == "not started" and not st.failed


def test_parse_epoch() -> None:
    assert remote.parse_epoch("1700000000.250000000\n") == pytest.approx(1700000000.25)
    assert remote.parse_epoch("1700000000.%N") == 1700000000.0  # busybox date
    assert remote.parse_epoch("garbage") is None
    real = remote.parse_epoch(subprocess.check_output(["date", "+%s.%N"], text=True))
    assert real is not None and real > 1.6e9 and not real.is_integer()
