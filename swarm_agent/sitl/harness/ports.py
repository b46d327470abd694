"""Free UDP ports for a run's MAVLink links and radio, picked at random below Linux's
ephemeral range."""

from __future__ import annotations

import errno
import random
import socket

from swarm_agent.sitl.harness.options import SitlError

PORT_RANGE = (20000, 32000)
"""Below Linux's ephemeral ports (32768–60999), so an outgoing socket never takes one."""


def _udp_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno in (errno.EADDRINUSE, errno.EACCES):
                return False
            raise
    return True


def port_free(port: int) -> bool:
    """No UDP socket on ``port`` (any address; one bound with SO_REUSEPORT also counts)."""
    return _udp_free("0.0.0.0", port) and _udp_free("127.0.0.1", port)


def pick_ports(n: int, rng: random.Random | None = None, tries: int = 200) -> list[int]:
    """``n`` free UDP ports from a random base in ``PORT_RANGE`` (consecutive when possible)."""
    rng = rng or random.Random()
    lo, hi = PORT_RANGE
    chosen: list[int] = []
    for _ in range(tries):
        base = rng.randrange(lo, hi - n)
        chosen = [p for p in range(base, base + n) if port_free(p)]
        if len(chosen) == n:
            return chosen
    raise SitlError(f"no {n} free UDP ports found in {lo}..{hi}")
