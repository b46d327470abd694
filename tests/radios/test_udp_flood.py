"""The UDP receive path under junk: the kernel frame filter, the kernel's drop count, and
a real flooder process (tools/udp_flood.py, loopback only, a few seconds) against a
radio that must still hear a genuine sender."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_agent.radios.base import FrameFilter
from swarm_agent.radios.udp import (
    DRAIN_BATCH,
    READ_BUDGET_PER_S,
    UdpBroadcastRadio,
    bpf_program,
)

ROOT = Path(__file__).resolve().parents[2]
FLOODER = ROOT / "tools" / "udp_flood.py"
LOOPBACK_BCAST = "127.255.255.255"
FILTER = FrameFilter(b"\xa7\x01", frozenset({31, 66}))
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux socket API")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def frame(n: int = 66, tail: bytes = b"") -> bytes:
    body = b"\xa7\x01" + tail
    return body + bytes(n - len(body))


def start_flooder(port: int, seconds: float, *extra: str) -> subprocess.Popen[str]:
    cpus = sorted(os.sched_getaffinity(0))
    return subprocess.Popen(
        [sys.executable, str(FLOODER), "--port", str(port), "--seconds", str(seconds), *extra],
        stdout=subprocess.PIPE,
        text=True,
        # Its own core where there are two (on a real network its CPU is someone else's).
        preexec_fn=(lambda: os.sched_setaffinity(0, {cpus[-1]})) if len(cpus) > 1 else None,
    )


def flooder_result(proc: subprocess.Popen[str]) -> dict[str, float]:
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    result: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    return result


def test_frame_filter_program_shape() -> None:
    prog = bpf_program(FILTER)
    # load length, two length tests, two (load byte, test) pairs, accept, drop
    assert len(prog) == 1 + 2 + 4 + 2
    assert prog[-1] == (0x06, 0, 0, 0) and prog[-2][0] == 0x06
    assert FILTER.passes(frame()) and FILTER.passes(frame(31))
    assert not FILTER.passes(frame(50)) and not FILTER.passes(b"\xa7\x02" + bytes(64))
    with pytest.raises(ValueError):
        FrameFilter(b"\xa7\x01", frozenset())


@linux_only
async def test_the_kernel_drops_what_cannot_be_a_frame_and_says_how_many() -> None:
    port = free_port()
    radio = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    radio.frame_filter = FILTER
    await radio.open()
    try:
        assert radio.kernel_filter
        assert radio.rcvbuf_bytes >= 2 * 212992  # larger than Linux's usual default
        frames = radio.frames()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            for junk in (os.urandom(66), frame(50), b"\xa7\x02" + bytes(64), b"\x00" + frame(65)):
                s.sendto(junk, (LOOPBACK_BCAST, port))
            s.sendto(frame(66, b"ok"), (LOOPBACK_BCAST, port))
            s.sendto(frame(31, b"ok"), (LOOPBACK_BCAST, port))
            got = [await asyncio.wait_for(anext(frames), 2.0) for _ in range(2)]
        assert got == [frame(66, b"ok"), frame(31, b"ok")]
        assert radio.stats.kernel_dropped == 4
        assert "filtered" not in radio.stats.dropped_by_reason  # never reached us
    finally:
        await radio.close()


@linux_only
async def test_a_full_receive_buffer_is_counted_as_kernel_drops() -> None:
    port = free_port()
    radio = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    radio.read_budget_per_s = 10_000_000  # read the buffer at once (the budget: below)
    await radio.open()
    try:
        assert radio.stats.kernel_dropped == 0
        # Stop reading, flood 40 000 datagrams (a few MB of buffer), read again.
        loop = asyncio.get_running_loop()
        assert radio._recv_sock is not None
        loop.remove_reader(radio._recv_sock.fileno())
        flooder_result(start_flooder(port, 10.0, "--count", "40000"))
        loop.add_reader(radio._recv_sock.fileno(), radio._drain)
        await asyncio.sleep(0.5)  # read what the buffer held
        # The kernel stamps its drop count on each datagram it queues: the next one
        # after the drops carries it.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"after", ("127.0.0.1", port))
        await asyncio.sleep(0.2)
        dropped = radio.stats.kernel_dropped
        assert dropped is not None and dropped > 0
        # Every datagram was either dropped by the kernel or read by us.
        overflow = radio.stats.dropped_by_reason.get("overflow", 0)
        assert dropped + radio.stats.frames_received + overflow == 40001
    finally:
        await radio.close()


@linux_only
@pytest.mark.parametrize("kind", ["random", "header"])
async def test_a_genuine_sender_is_heard_through_a_flood_and_timers_stay_on_time(
    kind: str,
) -> None:
    """A flooder process flat out for 3 s; a sender every 50 ms; a 10 Hz timer."""
    port = free_port()
    radio = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    radio.frame_filter = FILTER
    sender = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    await radio.open()
    await sender.open()
    loop = asyncio.get_running_loop()
    heard: set[bytes] = set()
    lateness: list[float] = []

    async def listen() -> None:
        async for f in radio.frames():
            if f.startswith(b"\xa7\x01GENUINE"):
                heard.add(f)

    async def ticker(stop: asyncio.Event) -> None:
        t = loop.time()
        while not stop.is_set():
            t += 0.1
            await asyncio.sleep(t - loop.time())
            lateness.append(loop.time() - t)

    stop = asyncio.Event()
    affinity = os.sched_getaffinity(0)
    if len(affinity) > 1:
        os.sched_setaffinity(0, {min(affinity)})
    listener = asyncio.create_task(listen())
    tick = asyncio.create_task(ticker(stop))
    flood = start_flooder(port, 3.0, "--kind", kind)
    sent = 0
    try:
        await asyncio.sleep(0.3)  # the flood is under way
        for k in range(40):  # 2 s
            await sender.send(frame(66, b"GENUINE" + k.to_bytes(2, "little")))
            sent += 1
            await asyncio.sleep(0.05)
        flooded = await asyncio.to_thread(flooder_result, flood)
        await asyncio.sleep(0.3)
    finally:
        stop.set()
        await tick
        listener.cancel()
        await radio.close()
        await sender.close()
        os.sched_setaffinity(0, affinity)
    assert flooded["sent"] > 100_000, flooded  # it really was a flood
    lateness.sort()
    p99 = lateness[int(0.99 * (len(lateness) - 1))]
    print(
        f"{kind}: flood {flooded['rate_per_s']:.0f}/s, heard {len(heard)}/{sent} genuine, "
        f"kernel dropped {radio.stats.kernel_dropped}, radio {radio.stats.dropped_by_reason}, "
        f"timer lateness p99 {p99 * 1000:.1f} ms"
    )
    assert p99 < 0.25  # a loaded two-core machine (CI): scheduling noise of tens of ms
    if kind == "random":
        # Junk never reaches user space: nothing is lost to the agent's own queue.
        assert len(heard) >= 0.9 * sent
        assert radio.stats.dropped_by_reason.get("overflow", 0) == 0
        assert radio.stats.frames_received <= sent + DRAIN_BATCH
    else:
        # Frame-shaped junk passes the filter; the read budget keeps the loop on time,
        # and the kernel drops what is over it (genuine frames among them).
        assert radio.stats.dropped_by_reason.get("throttled_slices", 0) > 0
        assert radio.stats.frames_received <= READ_BUDGET_PER_S * 4.0


@linux_only
async def test_the_read_budget_bounds_what_is_read_per_second() -> None:
    port = free_port()
    radio = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    radio.read_budget_per_s = 2_000
    await radio.open()
    try:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        flood = start_flooder(port, 2.0, "--rate", "20000")
        await asyncio.to_thread(flooder_result, flood)
        elapsed = loop.time() - t0
        # Nobody takes frames from the queue here: what was read is received or overflow.
        read = radio.stats.frames_received + radio.stats.dropped_by_reason.get("overflow", 0)
        assert read <= 2_000 * (elapsed + 0.1)
        assert read >= 0.5 * 2_000 * 2.0
        assert radio.stats.dropped_by_reason["throttled_slices"] > 10
    finally:
        await radio.close()
