"""Fault modes by radio URL (``?loss=0.3&latency=0.5``, ``?fault=KIND:K=V;...``): the
real UDP radio behind the simulator's fault wrappers, over real loopback sockets."""

from __future__ import annotations

import asyncio
import socket
from types import SimpleNamespace

import pytest

from swarm_agent.core.mission import Mission, MissionEvent
from swarm_agent.experiments.faults import FaultyRadio
from swarm_agent.radios.factory import open_radio, split_fault_options
from swarm_agent.radios.udp import UdpBroadcastRadio

BCAST = "127.255.255.255"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def test_fault_options_are_split_off_the_radio_url() -> None:
    assert split_fault_options("udp-broadcast://:47000") == ("udp-broadcast://:47000", "", 0)
    assert split_fault_options("udp-broadcast://:47000?loss=0.3&latency=0.5&jitter=0.1") == (
        "udp-broadcast://:47000",
        "loss:p=0.3;latency:mean_s=0.5,jitter_s=0.1",
        0,
    )
    clean, text, seed = split_fault_options(
        "udp-multicast://239.255.0.1:47000?ttl=2&fault=burst:p_enter=0.1,p_exit=0.25&fault_seed=7"
    )
    assert (clean, text, seed) == (
        "udp-multicast://239.255.0.1:47000?ttl=2",
        "burst:p_enter=0.1,p_exit=0.25",
        7,
    )
    # On mem:// loss and latency are the medium's own options.
    assert split_fault_options("mem://x?loss=0.2&fault=loss:p=0.1") == (
        "mem://x?loss=0.2",
        "loss:p=0.1",
        0,
    )


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("udp-broadcast://:47000?jitter=0.2", "jitter= needs latency="),
        ("udp-broadcast://:47000?loss=2", "fault[0].p"),
        ("udp-broadcast://:47000?loss=x", "fault[0].p"),
        ("udp-broadcast://:47000?fault=jam:p=1", "unknown fault kind 'jam'"),
        ("udp-broadcast://:47000?fault=starve:block_s=0.2,every_s=1", "'starve' is not a radio"),
        ("udp-broadcast://:47000?fault=", "fault= is empty"),
        ("udp-broadcast://:47000?fault_seed=3", "fault_seed= without any fault"),
        ("udp-broadcast://:47000?loss=0.1&loss=0.2", "'loss' given twice"),
        ("udp-broadcast://:47000?fault=loss:p", "expected KEY=VALUE"),
        ("udp-broadcast://:47000?loss=0.1&mtu=x", "mtu='x' is not a int"),
    ],
)
def test_bad_fault_options_are_refused_by_name(url: str, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        open_radio(url, node_id=3)


async def test_loss_and_latency_from_the_url_act_on_a_real_udp_radio() -> None:
    port = free_port()
    sender = UdpBroadcastRadio(port, BCAST)
    lossy = open_radio(f"udp-broadcast://{BCAST}:{port}?loss=0.5&fault_seed=1", node_id=2)
    slow = open_radio(f"udp-broadcast://{BCAST}:{port}?latency=0.3&jitter=0.05", node_id=3)
    assert isinstance(lossy, FaultyRadio) and isinstance(slow, FaultyRadio)
    loop = asyncio.get_running_loop()
    got: dict[str, list[tuple[float, bytes]]] = {"lossy": [], "slow": []}

    async def collect(name: str, radio: FaultyRadio) -> None:
        async for f in radio.frames():
            got[name].append((loop.time(), f))

    for r in (sender, lossy, slow):
        await r.open()
    tasks = [
        asyncio.create_task(collect("lossy", lossy)),
        asyncio.create_task(collect("slow", slow)),
    ]
    sent: dict[bytes, float] = {}
    try:
        n = 400
        for k in range(n):
            frame = k.to_bytes(4, "little") * 8
            sent[frame] = loop.time()
            await sender.send(frame)
            if k % 20 == 0:
                await asyncio.sleep(0.005)  # let the receivers drain their sockets
        await asyncio.sleep(0.6)
    finally:
        for r in (sender, lossy, slow):
            await r.close()
        for t in tasks:
            t.cancel()
    kept = len(got["lossy"])
    assert 0.38 * n <= kept <= 0.62 * n, kept  # half of them, drawn per frame
    assert lossy.stats.dropped_by_reason.get("fault_loss", 0) == n - kept
    assert len(got["slow"]) == n  # delayed, none lost
    delays = [t - sent[f] for t, f in got["slow"]]
    assert min(delays) >= 0.24 and max(delays) < 0.6, (min(delays), max(delays))


async def test_a_silent_transmitter_by_url_falls_silent_after_the_mission_start() -> None:
    """``at_s`` counts from the mission start of the agent the radio is attached to
    (``swarm-agent run`` attaches its agent)."""
    with pytest.raises(ValueError, match=r"fault\[0\].at_s: is required"):
        open_radio("udp-broadcast://:47000?fault=silent", node_id=4)
    port = free_port()
    listener = UdpBroadcastRadio(port, BCAST)
    mute = open_radio(f"udp-broadcast://{BCAST}:{port}?fault=silent:at_s=0.2", node_id=4)
    assert isinstance(mute, FaultyRadio)
    loop = asyncio.get_running_loop()
    mission = Mission(goals=((10.0, 0.0),))
    for ev in (MissionEvent.PREPARE, MissionEvent.READY, MissionEvent.START):
        mission.handle(ev, loop.time())
    mute.plan.attach([SimpleNamespace(mission=mission)])  # type: ignore[list-item]
    await listener.open()
    await mute.open()
    it = listener.frames()
    try:
        await mute.send(b"a" * 31)
        assert await asyncio.wait_for(anext(it), 1.0) == b"a" * 31  # before at_s
        await asyncio.sleep(0.3)
        await mute.send(b"b" * 31)
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(anext(it), 0.3)
        assert mute.stats.dropped_by_reason.get("fault_silent") == 1
    finally:
        await mute.close()
        await listener.close()
