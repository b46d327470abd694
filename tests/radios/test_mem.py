"""In-process radio medium: broadcast to all others, loss, latency, close."""

from __future__ import annotations

import asyncio
import random

import pytest

from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio


async def opened(medium: MemoryMedium, *ids: int) -> list[MemoryRadio]:
    radios = [MemoryRadio(medium, i) for i in ids]
    for r in radios:
        await r.open()
    return radios


def drain(r: MemoryRadio) -> list[bytes]:
    out: list[bytes] = []
    while not r._queue.empty():
        f = r._queue.get_nowait()
        assert f is not None
        out.append(f)
    return out


async def test_is_a_radio() -> None:
    r = MemoryRadio(MemoryMedium(), 1)
    assert isinstance(r, Radio) and r.max_frame_bytes == 100 and not r.healthy
    await r.open()
    assert r.healthy


async def test_broadcast_reaches_everyone_else_but_not_self() -> None:
    medium = MemoryMedium()
    a, b, c = await opened(medium, 1, 2, 3)
    await a.send(b"from-a")
    await b.send(b"from-b")
    assert drain(a) == [b"from-b"]
    assert drain(b) == [b"from-a"]
    assert drain(c) == [b"from-a", b"from-b"]
    assert a.stats.frames_sent == 1 and c.stats.frames_received == 2
    assert medium.counts["delivered"] == 4


async def test_same_node_id_is_not_delivered() -> None:
    medium = MemoryMedium()
    a, a2 = await opened(medium, 1, 1)
    await a.send(b"x")
    assert drain(a2) == []


async def test_frames_iterator_ends_on_close() -> None:
    medium = MemoryMedium()
    a, b = await opened(medium, 1, 2)
    got: list[bytes] = []

    async def reader() -> None:
        async for f in b.frames():
            got.append(f)

    task = asyncio.create_task(reader())
    await a.send(b"1")
    await a.send(b"2")
    await asyncio.sleep(0)
    await b.close()
    await asyncio.wait_for(task, 1.0)
    assert got == [b"1", b"2"]
    assert not b.healthy
    await a.send(b"3")  # a closed radio is no longer on the medium
    assert medium.counts["delivered"] == 2
    with pytest.raises(RadioError, match="closed"):
        await b.send(b"x")


async def test_oversize_and_unopened_sends_fail() -> None:
    medium = MemoryMedium(max_frame_bytes=10)
    r = MemoryRadio(medium, 1)
    with pytest.raises(RadioError, match="not open"):
        await r.send(b"x")
    await r.open()
    with pytest.raises(RadioError, match="11 bytes exceeds 10"):
        await r.send(b"x" * 11)
    assert r.stats.send_failures == 2


async def test_loss_is_seeded_and_reproducible() -> None:
    async def run(seed: int) -> list[int]:
        medium = MemoryMedium(loss=0.3, seed=seed)
        a, b = await opened(medium, 1, 2)
        for i in range(200):
            await a.send(bytes([i]))
        return [f[0] for f in drain(b)]

    first, again, other = await run(1), await run(1), await run(2)
    assert first == again and first != other
    assert 100 < len(first) < 180  # about 70 % delivered


async def test_loss_fn_per_pair() -> None:
    medium = MemoryMedium(loss_fn=lambda s, r: 1.0 if r == 3 else 0.0)
    a, b, c = await opened(medium, 1, 2, 3)
    await a.send(b"x")
    assert drain(b) == [b"x"] and drain(c) == []
    assert medium.counts["lost"] == 1


async def test_latency_uses_the_loop_clock() -> None:
    medium = MemoryMedium(latency_s=0.05)
    a, b = await opened(medium, 1, 2)
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    await a.send(b"late")
    assert drain(b) == []
    it = b.frames()
    assert await asyncio.wait_for(anext(it), 1.0) == b"late"
    assert loop.time() - t0 >= 0.05 - 1e-3


async def test_queue_overflow_is_counted() -> None:
    medium = MemoryMedium(queue_frames=3)
    a, b = await opened(medium, 1, 2)
    for _ in range(5):
        await a.send(b"x")
    assert len(drain(b)) == 3
    assert b.stats.dropped_by_reason == {"overflow": 2}


def test_bad_medium_options() -> None:
    with pytest.raises(ValueError, match="loss"):
        MemoryMedium(loss=1.5)
    with pytest.raises(ValueError, match="latency_s"):
        MemoryMedium(latency_s=-1)
    MemoryMedium(rng=random.Random(3))
