"""UDP broadcast/multicast radios over real loopback sockets."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
from collections.abc import AsyncIterator

import pytest

from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.radios.udp import UdpBroadcastRadio, UdpMulticastRadio

LOOPBACK_BCAST = "127.255.255.255"
GROUP = "239.255.47.1"
WAIT_S = 2.0  # a guard against hanging, not a timing requirement


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


async def next_frame(it: AsyncIterator[bytes]) -> bytes:
    return await asyncio.wait_for(anext(it), WAIT_S)


async def no_frame(it: AsyncIterator[bytes]) -> bool:
    """True when nothing arrives within 50 ms. The timeout closes the generator ``it``,
    so call this last on an iterator."""
    try:
        await asyncio.wait_for(anext(it), 0.05)
    except TimeoutError:
        return True
    return False


async def broadcast_radios(n: int) -> list[UdpBroadcastRadio]:
    port = free_port()
    radios = [UdpBroadcastRadio(port, LOOPBACK_BCAST) for _ in range(n)]
    for r in radios:
        await r.open()
    return radios


async def test_is_a_radio() -> None:
    (r,) = await broadcast_radios(1)
    try:
        assert isinstance(r, Radio) and r.healthy and r.max_frame_bytes == 100
        assert r.own_source is not None and r.own_source[0] == "127.0.0.1"
    finally:
        await r.close()
    assert not r.healthy


async def test_two_radios_on_one_port_exchange_and_filter_own() -> None:
    a, b = await broadcast_radios(2)
    try:
        ia, ib = a.frames(), b.frames()
        await a.send(b"hello from a")
        assert await next_frame(ib) == b"hello from a"
        await b.send(b"hello from b")
        # a's own broadcast came back to its socket first, and was dropped.
        assert await next_frame(ia) == b"hello from b"
        assert a.stats.dropped_by_reason == {"own": 1}
        assert b.stats.dropped_by_reason == {"own": 1}
        assert a.stats.frames_sent == 1 and a.stats.frames_received == 1
        assert await no_frame(ia) and await no_frame(ib)
    finally:
        await a.close()
        await b.close()


async def test_three_radios_each_hear_the_other_two() -> None:
    radios = await broadcast_radios(3)
    try:
        iters = [r.frames() for r in radios]
        for i, r in enumerate(radios):
            await r.send(f"frame {i}".encode())
        for i, it in enumerate(iters):
            got = {await next_frame(it), await next_frame(it)}
            assert got == {f"frame {j}".encode() for j in range(3) if j != i}
            assert await no_frame(it)
    finally:
        for r in radios:
            await r.close()


async def test_multicast_on_loopback() -> None:
    port = free_port()
    radios = [UdpMulticastRadio(GROUP, port, iface="127.0.0.1") for _ in range(3)]
    for r in radios:
        await r.open()
    try:
        iters = [r.frames() for r in radios]
        await radios[0].send(b"mc")
        assert await next_frame(iters[1]) == b"mc"
        assert await next_frame(iters[2]) == b"mc"
        assert await no_frame(iters[0])
        assert radios[0].stats.dropped_by_reason == {"own": 1}
    finally:
        for r in radios:
            await r.close()


async def test_another_process_on_the_same_machine() -> None:
    (r,) = await broadcast_radios(1)
    port = r.port
    script = f"""
import asyncio
from swarm_agent.radios.udp import UdpBroadcastRadio
async def main():
    r = UdpBroadcastRadio({port}, "{LOOPBACK_BCAST}")
    await r.open()
    it = r.frames()
    await r.send(b"from child")
    print((await asyncio.wait_for(anext(it), 5)).decode(), flush=True)
    await r.close()
asyncio.run(main())
"""
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-c", script, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        it = r.frames()
        assert await asyncio.wait_for(anext(it), 10.0) == b"from child"
        await r.send(b"from parent")
        out, err = await asyncio.wait_for(proc.communicate(), 10.0)
        assert proc.returncode == 0, err.decode()
        assert out.decode().strip() == "from parent"
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        await r.close()


async def test_frames_end_on_close() -> None:
    a, b = await broadcast_radios(2)
    got: list[bytes] = []
    first = asyncio.Event()

    async def reader() -> None:
        async for f in b.frames():
            got.append(f)
            first.set()

    task = asyncio.create_task(reader())
    await a.send(b"one")
    await asyncio.wait_for(first.wait(), WAIT_S)
    await b.close()
    await asyncio.wait_for(task, WAIT_S)
    assert got == [b"one"]
    await a.close()
    with pytest.raises(RadioError, match="not open"):
        await a.send(b"x")


async def test_mtu_limits_send_and_receive() -> None:
    port = free_port()
    a = UdpBroadcastRadio(port, LOOPBACK_BCAST)
    big = UdpBroadcastRadio(port, LOOPBACK_BCAST, mtu=200)
    await a.open()
    await big.open()
    try:
        with pytest.raises(RadioError, match="101 bytes exceeds mtu 100"):
            await a.send(b"x" * 101)
        assert a.stats.send_failures == 1
        await big.send(b"y" * 150)  # fine for big, too long for a
        await big.send(b"z" * 100)
        assert await next_frame(a.frames()) == b"z" * 100
        assert a.stats.dropped_by_reason["oversize"] == 1
    finally:
        await a.close()
        await big.close()


async def test_datagram_from_a_foreign_socket_is_delivered() -> None:
    """Filtering is by exact source (address, port), not by address alone."""
    (r,) = await broadcast_radios(1)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            s.sendto(b"unicast", ("127.0.0.1", r.port))
        assert await next_frame(r.frames()) == b"unicast"
    finally:
        await r.close()


def test_bad_parameters() -> None:
    with pytest.raises(ValueError, match="broadcast address must be an IPv4 address"):
        UdpBroadcastRadio(47000, "example.org")
    with pytest.raises(ValueError, match="port must be 1–65535"):
        UdpBroadcastRadio(0)
    with pytest.raises(ValueError, match="mtu"):
        UdpBroadcastRadio(47000, mtu=5000)
    with pytest.raises(ValueError, match=r"224\.0\.0\.0/4"):
        UdpMulticastRadio("10.0.0.1", 47000)
    with pytest.raises(ValueError, match="ttl"):
        UdpMulticastRadio(GROUP, 47000, ttl=300)
    with pytest.raises(ValueError, match="iface"):
        UdpMulticastRadio(GROUP, 47000, iface="lo")


async def test_open_failure_is_a_radio_error() -> None:
    # 203.0.113.123 (TEST-NET-3) is not a local address, so the send socket cannot bind it.
    r = UdpBroadcastRadio(free_port(), LOOPBACK_BCAST, iface="203.0.113.123")
    with pytest.raises(RadioError, match="cannot open"):
        await r.open()
    assert not r.healthy
