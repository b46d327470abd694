"""The fleet operations over ssh (asyncssh), run concurrently on every host.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import json
import os
import re
import time
import warnings
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_agent.fleet import remote
from swarm_agent.fleet.config import KEY_NAME, LOG_DIR, PROFILE_NAME, Fleet, Host

with warnings.catch_warnings():
    # asyncssh imports cryptography's DSA support, which warns on import.
    warnings.simplefilter("ignore")
    import asyncssh

if TYPE_CHECKING:
    from asyncssh import SSHClientConnection

OPERATIONS = ("check", "deploy", "start", "status", "stop", "collect")
#: A host whose clock is further off than this fails ``check``: neighbours' positions
#: are dead-reckoned from the senders' timestamps (SPEC §2).
MAX_CLOCK_OFFSET_S = 0.5
#: Extra seconds a remote command may take beyond what it waits for itself.
COMMAND_SLACK_S = 15.0


@dataclass
class HostResult:
    """The outcome of one operation on one host."""

    host: str
    ok: bool
    columns: dict[str, str] = field(default_factory=dict)
    """Values for the summary table, by column name."""
    error: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    """Machine-readable details (tests, JSON output)."""


@dataclass(frozen=True)
class Context:
    """What an operation needs besides the host and its connection."""

    fleet: Fleet
    out: Path | None = None
    wall: Callable[[], float] = time.time
    local_version: str = ""


class RemoteError(Exception):
    """A remote script reported an error (its ``error=`` line)."""


Operation = Callable[[Host, "SSHClientConnection", Context], Awaitable[HostResult]]


def connect_options(host: Host) -> dict[str, Any]:
    """Keyword arguments for ``asyncssh.connect``."""
    opts: dict[str, Any] = {
        "port": host.port,
        "connect_timeout": host.connect_timeout_s,
    }
    if host.user is not None:
        opts["username"] = host.user
    if host.ssh_key is not None:
        opts["client_keys"] = [str(host.ssh_key)]
    if host.known_hosts is False:
        opts["known_hosts"] = None  # asyncssh: no host key check at all
    elif host.known_hosts is not None:
        opts["known_hosts"] = str(host.known_hosts)
    return opts


def describe(exc: BaseException) -> str:
    """A one-line reason for a failed host."""
    if isinstance(exc, asyncssh.HostKeyNotVerifiable):
        return f"host key not verifiable: {exc.reason} (add the host to known_hosts)"
    if isinstance(exc, asyncssh.PermissionDenied):
        return f"ssh: permission denied ({exc.reason})"
    if isinstance(exc, asyncssh.DisconnectError):
        return f"ssh: {exc.reason}"
    if isinstance(exc, asyncssh.SFTPError):
        return f"sftp: {exc.reason}"
    if isinstance(exc, TimeoutError | asyncio.TimeoutError):
        return "connection timed out"
    if isinstance(exc, ConnectionRefusedError):
        return "connection refused"
    if isinstance(exc, OSError):
        return f"cannot connect: {exc.strerror or exc}"
    if isinstance(exc, RemoteError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


async def run_script(
    conn: SSHClientConnection, script: str, *, timeout_s: float = COMMAND_SLACK_S
) -> tuple[int, dict[str, list[str]], str]:
    """Run a script; returns (exit status, its ``key=value`` lines, raw output).

    Raises ``RemoteError`` with the script's ``error=`` message when it printed one.
    """
    try:
        proc = await conn.run(remote.wrap(script), check=False, timeout=timeout_s)
    except asyncssh.TimeoutError:
        raise RemoteError(f"remote command did not finish within {timeout_s:g} s") from None
    out = proc.stdout if isinstance(proc.stdout, str) else ""
    err = proc.stderr if isinstance(proc.stderr, str) else ""
    values = remote.parse_lines(out)
    if "error" in values:
        detail = " | ".join(values.get("console", []))
        msg = values["error"][0] + (f" {detail}" if detail else "")
        raise RemoteError(msg)
    status = proc.exit_status if proc.exit_status is not None else -1
    if status != 0 and not values:
        last = (err.strip() or out.strip()).splitlines()[-1:] or ["no output"]
        raise RemoteError(f"remote command failed (exit {status}): {last[0]}")
    return status, values, out


# ------------------------------------------------------------------ operations


async def clock_offset(
    conn: SSHClientConnection, wall: Callable[[], float], samples: int = 3
) -> tuple[float, float] | None:
    """(offset of the host's clock in s, its uncertainty: half the round trip)."""
    best: tuple[float, float] | None = None
    for _ in range(samples):
        t0 = wall()
        proc = await conn.run(remote.clock_script(), check=False, timeout=COMMAND_SLACK_S)
        t1 = wall()
        remote_t = remote.parse_epoch(proc.stdout if isinstance(proc.stdout, str) else "")
        if remote_t is None:
            continue
        cand = (remote_t - (t0 + t1) / 2, (t1 - t0) / 2)
        if best is None or cand[1] < best[1]:
            best = cand
    return best


async def op_check(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """Reachable; Python and swarm-agent versions; clock offset; deployed; running."""
    _, v, _ = await run_script(conn, remote.check_script(host))
    offset = await clock_offset(conn, ctx.wall)
    agent = remote.first(v, "agent")
    version = agent.split()[-1] if agent else ""
    problems = []
    if not agent:
        problems.append(
            f"swarm-agent not runnable: {remote.first(v, 'agent_error') or 'no output'}"
        )
    elif ctx.local_version and version != ctx.local_version:
        problems.append(f"swarm-agent {version} differs from the local {ctx.local_version}")
    if offset is None:
        problems.append("cannot read the host's clock")
    elif abs(offset[0]) > MAX_CLOCK_OFFSET_S:
        problems.append(
            f"clock off by {offset[0]:+.3f} s (more than {MAX_CLOCK_OFFSET_S:g} s): sync it"
            " (NTP, chrony)"
        )
    python = remote.first(v, "python")
    if not re.fullmatch(r"\d+\.\d+[\w.+-]*", python):
        python = ""  # the command's interpreter is not Python (a wrapper script)
    return HostResult(
        host.name,
        not problems,
        {
            "address": host.address,
            "python": python or "?",
            "swarm-agent": version or "missing",
            "clock offset": f"{offset[0]:+.3f} s ±{offset[1]:.3f}" if offset else "?",
            "deployed": remote.first(v, "deployed", "?"),
            "running": remote.first(v, "running", "?"),
        },
        "; ".join(problems),
        {
            "hostname": remote.first(v, "hostname"),
            "python": python,
            "swarm_agent": version,
            "clock_offset_s": offset[0] if offset else None,
            "clock_uncertainty_s": offset[1] if offset else None,
            "deployed": remote.first(v, "deployed") == "yes",
            "running": remote.first(v, "running") == "yes",
        },
    )


async def _put_private(sftp: Any, path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` so that it is never readable by others, even briefly.

    A temporary file is created with mode 0600, chmod-ed (in case it existed), written,
    then renamed over ``path``.
    """
    tmp = path + ".tmp"
    attrs = asyncssh.SFTPAttrs(permissions=0o600)
    async with sftp.open(tmp, "wb", attrs) as f:
        await sftp.chmod(tmp, 0o600)
        await f.write(data)
    await _replace(sftp, tmp, path)


async def _replace(sftp: Any, tmp: str, path: str) -> None:
    try:
        await sftp.posix_rename(tmp, path)
    except asyncssh.SFTPOpUnsupported:
        if await sftp.exists(path):
            await sftp.remove(path)
        await sftp.rename(tmp, path)


async def op_deploy(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """Copy the profile (as deployed) and the fleet key (mode 0600) to the host."""
    await run_script(conn, remote.mkdir_script(host))
    async with conn.start_sftp_client() as sftp:
        await _put_private(sftp, remote.sftp_path(host, KEY_NAME), ctx.fleet.key_bytes)
        profile = remote.sftp_path(host, PROFILE_NAME)
        async with sftp.open(profile + ".tmp", "wb") as f:
            await f.write(host.profile_text.encode("utf-8"))
        await _replace(sftp, profile + ".tmp", profile)
        key_mode = (await sftp.stat(remote.sftp_path(host, KEY_NAME))).permissions
    mode = (key_mode or 0) & 0o777
    ok = mode & 0o077 == 0
    return HostResult(
        host.name,
        ok,
        {"uav": str(host.uav_id), "workdir": host.workdir, "files": f"{PROFILE_NAME}, {KEY_NAME}"},
        "" if ok else f"{KEY_NAME} has mode {mode:04o} on the host",
        {"key_mode": mode},
    )


async def op_start(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """Start the agent detached; fails when it is already running or dies at once."""
    _, v, _ = await run_script(
        conn, remote.start_script(host), timeout_s=remote.START_WAIT_S + COMMAND_SLACK_S
    )
    pid = remote.first(v, "pid")
    return HostResult(
        host.name,
        bool(pid),
        {"uav": str(host.uav_id), "pid": pid, "log": f"{host.workdir}/{LOG_DIR}"},
        "" if pid else "no pid reported",
        {"pid": int(pid) if pid.isdigit() else None},
    )


async def op_status(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """The agent process and its mission state from the end of its log."""
    _, _, out = await run_script(conn, remote.status_script(host))
    st = remote.parse_status(out)
    error = ""
    if st.failed:
        error = st.alarm_reason or f"agent {st.process}, final state {st.final_state or '?'}"
    return HostResult(
        host.name,
        not st.failed,
        {
            "uav": str(host.uav_id),
            "process": st.process + (f" {st.pid}" if st.pid else ""),
            "state": st.final_state or st.state or "-",
            "last log": f"{st.log_age_s:.1f} s ago" if st.log_age_s is not None else "-",
            "rx/tx": (
                f"{st.frames_received}/{st.frames_sent}" if st.frames_received is not None else "-"
            ),
        },
        error,
        {
            "process": st.process,
            "pid": st.pid,
            "state": st.state,
            "final_state": st.final_state,
            "alarm_reason": st.alarm_reason,
            "frames_received": st.frames_received,
            "frames_sent": st.frames_sent,
            "log_age_s": st.log_age_s,
        },
    )


async def op_stop(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """SIGTERM (land and exit), then SIGKILL after the stop timeout (a failure)."""
    _, v, _ = await run_script(
        conn, remote.stop_script(host), timeout_s=host.stop_timeout_s + COMMAND_SLACK_S
    )
    result = remote.first(v, "result", "?")
    ok = result in ("stopped", "not running", "not started")
    return HostResult(
        host.name,
        ok,
        {"uav": str(host.uav_id), "agent": result},
        "" if ok else f"did not exit within {host.stop_timeout_s:g} s: killed",
        {"result": result},
    )


async def op_collect(host: Host, conn: SSHClientConnection, ctx: Context) -> HostResult:
    """Download the host's log directory into ``OUT/<host>/``."""
    if ctx.out is None:
        raise ValueError("collect needs an output directory")
    dest = ctx.out / host.name
    logs = remote.sftp_path(host, LOG_DIR)
    async with conn.start_sftp_client() as sftp:
        if not await sftp.isdir(logs):
            raise RemoteError(f"no log directory {host.workdir}/{LOG_DIR} (never started?)")
        names = sorted(n for n in await sftp.listdir(logs) if n not in (".", ".."))
        if not names:
            raise RemoteError(f"{host.workdir}/{LOG_DIR} is empty")
        dest.mkdir(parents=True, exist_ok=True)
        await sftp.get([f"{logs}/{n}" for n in names], str(dest), recurse=True, preserve=True)
    files = [p for p in dest.rglob("*") if p.is_file()]
    size = sum(p.stat().st_size for p in files)
    has_log = (dest / host.log_name).is_file()
    # Recorded in fleet.json so that `swarm-agent report` can line the hosts' logs up.
    offset = await clock_offset(conn, ctx.wall)
    return HostResult(
        host.name,
        has_log,
        {"uav": str(host.uav_id), "files": str(len(files)), "bytes": str(size), "dir": str(dest)},
        "" if has_log else f"no {host.log_name} among the logs",
        {
            "dir": str(dest),
            "files": sorted(str(p.relative_to(dest)) for p in files),
            "clock_offset_s": offset[0] if offset else None,
            "clock_uncertainty_s": offset[1] if offset else None,
        },
    )


OPS: dict[str, Operation] = {
    "check": op_check,
    "deploy": op_deploy,
    "start": op_start,
    "status": op_status,
    "stop": op_stop,
    "collect": op_collect,
}


async def _on_host(op: Operation, host: Host, ctx: Context) -> HostResult:
    try:
        async with asyncssh.connect(host.address, **connect_options(host)) as conn:
            return await op(host, conn, ctx)
    except Exception as exc:  # one host's failure, whatever it is, must not stop the rest
        return HostResult(host.name, False, {}, describe(exc))


async def run_operation(name: str, hosts: Sequence[Host], ctx: Context) -> list[HostResult]:
    """Run operation ``name`` on every host concurrently; results in host order."""
    op = OPS[name]
    results = await asyncio.gather(*(_on_host(op, h, ctx) for h in hosts))
    if name == "collect" and ctx.out is not None:
        _write_manifest(ctx, hosts, results)
    return list(results)


def _write_manifest(ctx: Context, hosts: Sequence[Host], results: Sequence[HostResult]) -> None:
    """``OUT/fleet.json``: which host flew which UAV, and where its logs are."""
    assert ctx.out is not None
    ctx.out.mkdir(parents=True, exist_ok=True)
    manifest = {
        "fleet": ctx.fleet.source,
        "collected_at": ctx.wall(),
        "hosts": [
            {
                "name": h.name,
                "address": h.address,
                "uav": h.uav_id,
                "log": f"{h.name}/{h.log_name}",
                "ok": r.ok,
                "error": r.error,
                "clock_offset_s": r.data.get("clock_offset_s"),
            }
            for h, r in zip(hosts, results, strict=True)
        ],
    }
    tmp = ctx.out / "fleet.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, ctx.out / "fleet.json")
