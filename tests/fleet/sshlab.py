"""Real OpenSSH servers for the fleet tests: one on loopback, and UAV hosts in network
namespaces joined by a bridge. conftest.py exports the fixtures.

Both need root (sshd logs users in by switching to them; namespaces need
CAP_SYS_ADMIN) and /usr/sbin/sshd; without them the tests skip and say why. The
namespace lab touches nothing outside its own namespaces: the bridge lives in a
namespace of its own, every address is in 10.99.0.0/24 inside the lab, and the fleet
commands run in a "base station" namespace on the same bridge.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import asyncssh

SSHD = Path("/usr/sbin/sshd")
START_WAIT_S = 10.0  # a guard against hanging, not a timing requirement


def sshd_missing_reason() -> str | None:
    """Why the real-sshd tests cannot run here, or None."""
    if os.geteuid() != 0:
        return "needs root: sshd must switch to the login user"
    if not SSHD.is_file():
        return f"{SSHD} is missing (apt-get install -y --no-install-recommends openssh-server)"
    return None


@dataclass
class SshKeys:
    """A client key, and the host key shared by the test servers."""

    dir: Path
    client_key: Path
    authorized_keys: Path
    host_key: Path
    host_public: str

    def known_hosts(self, path: Path, addresses: list[str]) -> Path:
        lines = [f"{a} {self.host_public}" for a in addresses]
        path.write_text("\n".join(lines) + "\n")
        return path


def make_keys(d: Path) -> SshKeys:
    d.mkdir(parents=True, exist_ok=True)
    client = asyncssh.generate_private_key("ssh-ed25519")
    client_key = d / "id_ed25519"
    client.write_private_key(str(client_key))
    client_key.chmod(0o600)
    authorized = d / "authorized_keys"
    authorized.write_bytes(client.export_public_key())
    host = asyncssh.generate_private_key("ssh-ed25519")
    host_key = d / "ssh_host_ed25519_key"
    host.write_private_key(str(host_key))
    host_key.chmod(0o600)
    public = host.export_public_key().decode().split()
    return SshKeys(d, client_key, authorized, host_key, f"{public[0]} {public[1]}")


@dataclass
class Sshd:
    proc: subprocess.Popen[bytes]
    log: Path

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def start_sshd(d: Path, keys: SshKeys, address: str, port: int, netns: str | None = None) -> Sshd:
    """``sshd -D`` on ``address:port`` with a private config, optionally in ``netns``."""
    d.mkdir(parents=True, exist_ok=True)
    # sshd insists on its privilege separation directory (made by the service normally).
    Path("/run/sshd").mkdir(mode=0o755, exist_ok=True)
    pidfile = d / "sshd.pid"
    cfg = d / "sshd_config"
    cfg.write_text(
        "\n".join(
            [
                f"ListenAddress {address}:{port}",
                f"HostKey {keys.host_key}",
                f"PidFile {pidfile}",
                f"AuthorizedKeysFile {keys.authorized_keys}",
                "StrictModes no",
                "UsePAM no",
                "PasswordAuthentication no",
                "KbdInteractiveAuthentication no",
                "PermitRootLogin prohibit-password",
                "Subsystem sftp internal-sftp",
                "LogLevel ERROR",
                "",
            ]
        )
    )
    log = d / "sshd.log"
    argv = [str(SSHD), "-D", "-e", "-f", str(cfg)]
    if netns is not None:
        argv = ["ip", "netns", "exec", netns, *argv]
    with open(log, "wb") as fh:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=fh, stderr=fh)
    sshd = Sshd(proc, log)
    deadline = time.monotonic() + START_WAIT_S
    while not pidfile.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            sshd.stop()
            raise RuntimeError(f"sshd did not start: {log.read_text()[-500:]}")
        time.sleep(0.02)
    return sshd


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Loopback:
    """One sshd on 127.0.0.1."""

    dir: Path
    keys: SshKeys
    port: int
    known_hosts: Path
    sshd: Sshd


@pytest.fixture(scope="module")
def loopback_sshd(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Loopback]:
    reason = sshd_missing_reason()
    if reason:
        pytest.skip(reason)
    d = tmp_path_factory.mktemp("sshd")
    keys = make_keys(d / "keys")
    port = free_tcp_port()
    sshd = start_sshd(d / "server", keys, "127.0.0.1", port)
    known = keys.known_hosts(d / "known_hosts", [f"[127.0.0.1]:{port}"])
    try:
        yield Loopback(d, keys, port, known, sshd)
    finally:
        sshd.stop()


# ---------------------------------------------------------------- namespace lab

SUBNET = "10.99.0"
BROADCAST = f"{SUBNET}.255"
CTL_ADDRESS = f"{SUBNET}.1"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


@dataclass
class LabHost:
    name: str
    netns: str
    address: str
    dir: Path


@dataclass
class Lab:
    """UAV hosts in namespaces on one bridge, each with its own sshd; a base station."""

    dir: Path
    keys: SshKeys
    known_hosts: Path
    ctl_netns: str
    hosts: list[LabHost]
    namespaces: list[str] = field(default_factory=list)
    servers: list[Sshd] = field(default_factory=list)

    def in_ctl(self, *argv: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
        """Run a command in the base station's namespace."""
        return subprocess.run(
            ["ip", "netns", "exec", self.ctl_netns, *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
        )


def netns_missing_reason() -> str | None:
    reason = sshd_missing_reason()
    if reason:
        return reason
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    probe = f"saprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"cannot create network namespaces: {exc.stderr.decode().strip()}"
    _ip("netns", "del", probe)
    return None


def _teardown(lab: Lab) -> None:
    # Everything still running in the lab's namespaces was started by the test (sshd,
    # its sessions, agents): end it by pid, then remove the namespaces.
    for srv in lab.servers:
        srv.stop()
    for ns in lab.namespaces:
        out = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
        for pid in out.stdout.split():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
    for ns in reversed(lab.namespaces):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture(scope="module")
def netns_lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    reason = netns_missing_reason()
    if reason:
        pytest.skip(reason)
    d = tmp_path_factory.mktemp("lab")
    keys = make_keys(d / "keys")
    prefix = f"sa{os.getpid() % 100000}"
    bridge_ns, ctl_ns = f"{prefix}br", f"{prefix}ctl"
    hosts = [
        LabHost(f"uav{i}", f"{prefix}h{i}", f"{SUBNET}.{10 + i}", d / f"uav{i}") for i in (1, 2, 3)
    ]
    lab = Lab(
        d,
        keys,
        keys.known_hosts(d / "known_hosts", [h.address for h in hosts]),
        ctl_ns,
        hosts,
    )
    try:
        _ip("netns", "add", bridge_ns)
        lab.namespaces.append(bridge_ns)
        _ip("-n", bridge_ns, "link", "add", "br0", "type", "bridge")
        _ip("-n", bridge_ns, "link", "set", "br0", "up")
        members = [(ctl_ns, CTL_ADDRESS)] + [(h.netns, h.address) for h in hosts]
        for n, (ns, address) in enumerate(members):
            _ip("netns", "add", ns)
            lab.namespaces.append(ns)
            port, peer = f"p{n}", f"e{n}"
            _ip("-n", bridge_ns, "link", "add", port, "type", "veth", "peer", "name", peer)
            _ip("-n", bridge_ns, "link", "set", peer, "netns", ns)
            _ip("-n", bridge_ns, "link", "set", port, "master", "br0")
            _ip("-n", bridge_ns, "link", "set", port, "up")
            _ip("-n", ns, "link", "set", peer, "name", "eth0")
            _ip("-n", ns, "addr", "add", f"{address}/24", "broadcast", BROADCAST, "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        for h in hosts:
            lab.servers.append(start_sshd(h.dir / "sshd", keys, h.address, 22, h.netns))
        yield lab
    finally:
        _teardown(lab)
