"""The shell scripts the fleet runs on a host, and the parsing of what they print. Pure
functions, no I/O.

More in docs/modules.md."""

from __future__ import annotations

import json
import math
import posixpath
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from swarm_agent.fleet.config import KEY_NAME, LOG_DIR, PID_NAME, PROFILE_NAME, Host

#: ``stop`` polls the agent this often while it lands.
STOP_POLL_S = 0.2
#: ``start`` waits up to this long for the agent's log to appear (it is written once
#: the profile has been checked); an agent that exits meanwhile (a bad profile on the
#: host: exit code 2) fails the start with its console output.
START_WAIT_S = 10.0
START_POLL_S = 0.1

# The agent is alive when the pid runs and (where /proc exists) it is our agent:
# after a reboot agent.pid may name an unrelated process, which stop must not kill.
_ALIVE = (
    'alive() { kill -0 "$1" 2>/dev/null || return 1; '
    'if [ -d "/proc/$1" ]; then '
    f"tr '\\000' '\\n' < \"/proc/$1/cmdline\" 2>/dev/null | grep -qx {PROFILE_NAME}; fi; }}"
)


# A process we have just started is ours whatever its command line says (between fork
# and exec it is still a copy of the shell), so start only asks that it has not
# exited: not gone, and not a zombie waiting to be reaped by the shell.
_RUNNING = (
    'running() { kill -0 "$1" 2>/dev/null || return 1; '
    'if [ -r "/proc/$1/stat" ]; then '
    '[ "$(sed \'s/.*) //\' "/proc/$1/stat" | cut -c 1)" != Z ]; fi; }'
)


def shell_dir(workdir: str) -> str:
    """``workdir`` as one shell word: ``~/x`` becomes ``"$HOME"/'x'`` (quotes stop ``~``)."""
    if workdir == "~":
        return '"$HOME"'
    if workdir.startswith("~/"):
        rest = workdir[2:].rstrip("/")
        return '"$HOME"/' + shlex.quote(rest) if rest else '"$HOME"'
    return shlex.quote(workdir)


def sftp_dir(workdir: str) -> str:
    """``workdir`` for SFTP, whose relative paths start at the user's home."""
    if workdir == "~":
        return "."
    if workdir.startswith("~/"):
        return workdir[2:].rstrip("/") or "."
    return workdir


def sftp_path(host: Host, *names: str) -> str:
    """A path inside the host's working directory, for SFTP."""
    return posixpath.join(sftp_dir(host.workdir), *names)


def wrap(script: str) -> str:
    """The command line for ssh exec: the script under ``sh -c``."""
    return "sh -c " + shlex.quote(script)


def command_words(host: Host) -> str:
    return " ".join(shlex.quote(w) for w in host.command)


def _cd(host: Host) -> str:
    d = shell_dir(host.workdir)
    return (
        f"cd {d} 2>/dev/null || {{ echo error=no working directory "
        f"{shlex.quote(host.workdir)}: run fleet deploy first; exit 3; }}"
    )


def clock_script() -> str:
    return "date +%s.%N"


def check_script(host: Host) -> str:
    """Versions of swarm-agent and its Python, whether deployed, whether running."""
    cmd = command_words(host)
    first = shlex.quote(host.command[0])
    return "\n".join(
        [
            _ALIVE,
            'echo "hostname=$(uname -n)"',
            f"if out=$({cmd} --version 2>&1); then "
            'echo "agent=$(echo "$out" | head -n 1)"; '
            'else echo "agent_error=$(echo "$out" | tail -n 1)"; fi',
            # The interpreter of the swarm-agent script (its #! line), or the command
            # itself when it is the interpreter (["python3", "-m", "swarm_agent"]).
            f"sa=$(command -v {first} 2>/dev/null) || sa=",
            'py=""',
            'if [ -n "$sa" ] && [ -f "$sa" ] && [ "$(head -c 2 "$sa" 2>/dev/null)" = "#!" ]; then '
            "py=$(head -n 1 \"$sa\" | sed 's/^#![[:space:]]*//'); "
            'elif [ -n "$sa" ]; then py="$sa"; fi',
            'if [ -n "$py" ]; then '
            "echo \"python=$($py -c 'import platform; print(platform.python_version())' 2>&1"
            ' | tail -n 1)"; fi',
            f"if cd {shell_dir(host.workdir)} 2>/dev/null; then "
            f"if [ -f {PROFILE_NAME} ] && [ -f {KEY_NAME} ]; then echo deployed=yes; "
            "else echo deployed=no; fi; "
            f'if [ -f {PID_NAME} ] && alive "$(cat {PID_NAME})"; then echo running=yes; '
            "else echo running=no; fi; "
            "else echo deployed=no; echo running=no; fi",
        ]
    )


def mkdir_script(host: Host) -> str:
    """Create the working directory (owner only) and its log directory."""
    d = shell_dir(host.workdir)
    return f"umask 077 && mkdir -p {d} && cd {d} && mkdir -p {LOG_DIR} && echo ok=yes"


def start_script(host: Host) -> str:
    """Start the agent detached: its own session, output in the log directory.

    A previous run's logs are moved aside (``logs.<time>.<pid>``) so that status and
    collect see this run only. Refuses when the agent is already running.
    """
    cmd = command_words(host)
    log = shlex.quote(f"{LOG_DIR}/{host.log_name}")
    polls = math.ceil(START_WAIT_S / START_POLL_S)
    return "\n".join(
        [
            _ALIVE,
            _RUNNING,
            _cd(host),
            f"if [ ! -f {PROFILE_NAME} ] || [ ! -f {KEY_NAME} ]; then "
            "echo error=not deployed: run fleet deploy first; exit 3; fi",
            f'if [ -f {PID_NAME} ] && alive "$(cat {PID_NAME})"; then '
            f'echo "error=already running (pid $(cat {PID_NAME}))"; exit 3; fi',
            f'if [ -d {LOG_DIR} ] && [ -n "$(ls -A {LOG_DIR})" ]; then '
            f'mv {LOG_DIR} "{LOG_DIR}.$(date +%Y%m%d-%H%M%S).$$"; fi',
            f"mkdir -p {LOG_DIR}",
            # setsid: a session of its own, so closing the ssh channel does not end it.
            # Not setsid -f: without job control the child is no group leader, so
            # setsid does not fork and $! is the agent's pid (and its group's id).
            f"nohup setsid {cmd} run --profile {PROFILE_NAME} --log-dir {LOG_DIR} --quiet"
            f" </dev/null >{LOG_DIR}/console.log 2>&1 &",
            "pid=$!",
            f'echo "$pid" > {PID_NAME}',
            "i=0",
            f'while [ "$i" -lt {polls} ] && running "$pid" && [ ! -s {log} ]; do '
            f"sleep {START_POLL_S:g}; i=$((i + 1)); done",
            'if running "$pid"; then echo "pid=$pid"; else '
            'echo "error=the agent exited at once:"; '
            f"tail -n 5 {LOG_DIR}/console.log | sed 's/^/console=/'; exit 3; fi",
        ]
    )


def status_script(host: Host) -> str:
    """The agent process and the tail of its log."""
    log = shlex.quote(f"{LOG_DIR}/{host.log_name}")
    return "\n".join(
        [
            _ALIVE,
            _cd(host),
            f"if [ -f {PID_NAME} ]; then pid=$(cat {PID_NAME}); "
            'if alive "$pid"; then echo "process=running $pid"; '
            'else echo "process=exited $pid"; fi; '
            "else echo process=none; fi",
            f"if [ -f {log} ]; then",
            '  echo "now=$(date +%s.%N)"',
            f"  tail -n 3 {log} | sed 's/^/last=/'",
            f"  grep -F '\"event\":\"agent_stop\"' {log} | tail -n 1 | sed 's/^/stop=/'",
            f"  grep -F '\"event\":\"alarm\"' {log} | tail -n 1 | sed 's/^/alarm=/'",
            "fi",
        ]
    )


def stop_script(host: Host) -> str:
    """SIGTERM (the agent lands and exits), then SIGKILL to its group after the timeout."""
    polls = max(1, math.ceil(host.stop_timeout_s / STOP_POLL_S))
    return "\n".join(
        [
            _ALIVE,
            _cd(host),
            f"if [ ! -f {PID_NAME} ]; then echo result=not started; exit 0; fi",
            f"pid=$(cat {PID_NAME})",
            'if ! alive "$pid"; then echo result=not running; exit 0; fi',
            'kill -TERM "$pid"',
            "i=0",
            f'while [ "$i" -lt {polls} ] && alive "$pid"; do sleep {STOP_POLL_S:g}; '
            "i=$((i + 1)); done",
            'if alive "$pid"; then kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid"; '
            "echo result=killed; else echo result=stopped; fi",
        ]
    )


# ------------------------------------------------------------------- parsing


def parse_lines(text: str) -> dict[str, list[str]]:
    """``key=value`` lines; a key may repeat (values in order); other lines are ignored."""
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        key, sep, value = line.partition("=")
        if sep and key.isidentifier():
            out.setdefault(key, []).append(value)
    return out


def first(values: Mapping[str, Sequence[str]], key: str, default: str = "") -> str:
    got = values.get(key)
    return got[0] if got else default


def parse_epoch(text: str) -> float | None:
    """Seconds since the epoch from ``date +%s.%N`` (``%N`` may be unsupported)."""
    text = text.strip()
    try:
        return float(text)
    except ValueError:
        head = text.split(".", 1)[0]
        return float(head) if head.isdigit() else None


@dataclass(frozen=True)
class AgentStatus:
    """What ``status`` found on one host."""

    process: str
    """``running``, ``exited`` or ``not started``."""
    pid: int | None
    state: str | None
    """Mission state of the last log record; None without a log."""
    log_age_s: float | None
    """Seconds since the last log record, by the host's clock."""
    final_state: str | None
    """From the ``agent_stop`` record, once the agent has finished."""
    alarm_reason: str | None
    frames_received: int | None
    frames_sent: int | None

    @property
    def failed(self) -> bool:
        """ALARM, or the agent gone without finishing DONE."""
        if self.state == "ALARM" or self.final_state == "ALARM":
            return True
        if self.process == "exited":
            return self.final_state != "DONE"
        return False


def _records(lines: Sequence[str]) -> list[dict[str, Any]]:
    out = []
    for line in lines:
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a line cut by a flush in progress
        if isinstance(rec, dict):
            out.append(rec)
    return out


def parse_status(text: str) -> AgentStatus:
    """The output of ``status_script``."""
    v = parse_lines(text)
    kind, _, pid_text = first(v, "process", "none").partition(" ")
    process = {"running": "running", "exited": "exited"}.get(kind, "not started")
    pid = int(pid_text) if pid_text.strip().isdigit() else None
    last = _records(v.get("last", []))
    stop = _records(v.get("stop", []))
    alarm = _records(v.get("alarm", []))
    now = parse_epoch(first(v, "now"))
    state = log_age = None
    if last:
        rec = last[-1]
        state = str(rec.get("state")) if rec.get("state") is not None else None
        ts = rec.get("ts")
        if now is not None and isinstance(ts, int | float):
            log_age = max(0.0, now - float(ts))
    final = reason = None
    received = sent = None
    if stop:
        rec = stop[-1]
        final = str(rec["final_state"]) if rec.get("final_state") is not None else None
        reason = str(rec["alarm_reason"]) if rec.get("alarm_reason") else None
        radio = rec.get("radio")
        if isinstance(radio, dict):
            r, s = radio.get("frames_received"), radio.get("frames_sent")
            received = r if isinstance(r, int) else None
            sent = s if isinstance(s, int) else None
    if reason is None and alarm:
        got = alarm[-1].get("reason")
        reason = str(got) if got else None
    return AgentStatus(process, pid, state, log_age, final, reason, received, sent)
