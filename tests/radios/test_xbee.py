"""XBeeRadio through the real digi-xbee and pyserial code, on emulated XBee 3 802.15.4 modules."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager

import pytest

from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.radios.xbee import XBeeRadio, from_url
from swarm_agent.radios.xbee_emulator import XBeeEmulator

SPECIAL = bytes([0x7E, 0x7D, 0x11, 0x13])


@asynccontextmanager
async def radios(emu: XBeeEmulator) -> AsyncIterator[list[XBeeRadio]]:
    rs = [XBeeRadio(p) for p in emu.ports]
    try:
        await asyncio.gather(*(r.open() for r in rs))
        yield rs
    finally:
        for r in rs:
            await r.close()


@pytest.fixture
def emu3() -> Iterator[XBeeEmulator]:
    with XBeeEmulator(3, escaped=True) as emu:
        yield emu


async def receive(radio: XBeeRadio, n: int) -> list[bytes]:
    """The next ``n`` frames; the timeout only bounds a failing test."""
    it = radio.frames()
    return [await asyncio.wait_for(anext(it), 5.0) for _ in range(n)]


def no_radio_threads() -> bool:
    return not any(
        t.is_alive() and (t.name.startswith("xbee-rx") or type(t).__name__ == "PacketListener")
        for t in threading.enumerate()
    )


@pytest.mark.parametrize(
    ("escaped", "short_addresses"),
    [(True, True), (False, True), (True, False), (False, False)],
    ids=["AP2-rx16", "AP1-rx16", "AP2-rx64", "AP1-rx64"],
)
async def test_two_radios_exchange_frames_both_ways(escaped: bool, short_addresses: bool) -> None:
    with XBeeEmulator(2, escaped=escaped, short_addresses=short_addresses) as emu:
        async with radios(emu) as (a, b):
            assert isinstance(a, Radio)
            assert a.healthy and b.healthy
            assert a.max_frame_bytes == 100
            assert a.module_max_payload == (108 if short_addresses else 102)
            full = SPECIAL * 25
            await a.send(b"a->b " + SPECIAL)
            await a.send(full)
            await b.send(b"b->a")
            assert await receive(b, 2) == [b"a->b " + SPECIAL, full]
            assert await receive(a, 1) == [b"b->a"]
            assert (a.stats.frames_sent, a.stats.frames_received) == (2, 1)
            assert (b.stats.frames_sent, b.stats.frames_received) == (1, 2)
            assert a.stats.send_failures == b.stats.send_failures == 0
        assert emu.stats.bad_frames == 0
    assert no_radio_threads()


async def test_broadcast_reaches_both_others_and_not_the_sender(emu3: XBeeEmulator) -> None:
    async with radios(emu3) as (a, b, c):
        await a.send(b"from a")
        await b.send(b"from b")
        assert await receive(c, 2) == [b"from a", b"from b"]
        assert await receive(b, 1) == [b"from a"]
        # Had a heard its own broadcast it would have come before b's.
        assert await receive(a, 1) == [b"from b"]


async def test_frames_arrive_in_order_without_remote_queries(emu3: XBeeEmulator) -> None:
    async with radios(emu3) as (a, b, _):
        at_commands = emu3.stats.at_commands
        sent = [i.to_bytes(2, "big") * 10 for i in range(60)]
        for frame in sent:
            await a.send(frame)
        assert await receive(b, len(sent)) == sent
        # Stock digi-xbee would ask each new 16-bit sender for its SH/SL (remote AT) and
        # stall its reader meanwhile; a broadcast radio has no use for that.
        assert emu3.stats.at_commands == at_commands


async def test_oversized_frame_is_refused_before_it_reaches_the_module(
    emu3: XBeeEmulator,
) -> None:
    async with radios(emu3) as (a, _, _):
        before = emu3.stats.transmit_requests
        with pytest.raises(RadioError, match="101 bytes exceeds the XBee maximum of 100"):
            await a.send(bytes(101))
        assert emu3.stats.transmit_requests == before
        assert a.stats.frames_sent == 0


async def test_module_np_below_100_lowers_the_limit() -> None:
    with XBeeEmulator(2, encryption=True) as emu:
        async with radios(emu) as (a, b):
            assert a.module_max_payload == 95 and a.max_frame_bytes == 95
            with pytest.raises(RadioError, match="exceeds"):
                await a.send(bytes(96))
            await a.send(bytes(95))
            assert await receive(b, 1) == [bytes(95)]


async def test_failed_transmit_status_raises_and_is_counted(emu3: XBeeEmulator) -> None:
    async with radios(emu3) as (a, b, _):
        emu3.jam(0)
        with pytest.raises(RadioError, match="transmit status"):
            await a.send(b"jammed")
        assert a.stats.send_failures == 1 and a.stats.frames_sent == 0
        assert a.healthy  # a busy channel is not a lost port
        emu3.jam(0, None)
        await a.send(b"clear")
        assert await receive(b, 1) == [b"clear"]
        assert a.stats.frames_sent == 1


async def test_loss_drops_a_seeded_share_of_frames() -> None:
    n = 120
    with XBeeEmulator(2, loss=0.5, seed=3) as emu:
        async with radios(emu) as (a, b):
            for i in range(n):
                await a.send(i.to_bytes(2, "big"))
            # Each send waited for its TX status, which the emulator sends after delivering.
            delivered = emu.stats.delivered
            assert delivered + emu.stats.lost == n
            assert 0.35 * n < emu.stats.lost < 0.65 * n
            got = await receive(b, delivered)
            ids = [int.from_bytes(f, "big") for f in got]
            assert ids == sorted(set(ids))
            assert b.stats.frames_received == delivered
            assert a.stats.frames_sent == n and a.stats.send_failures == 0


async def test_unplugged_port_makes_the_radio_unhealthy_and_sends_fail(
    emu3: XBeeEmulator, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    async with radios(emu3) as (a, b, c):
        emu3.unplug(1)
        for _ in range(250):  # a bound for a failing test, not a speed target
            if not b.healthy:
                break
            await asyncio.sleep(0.02)
        assert not b.healthy
        assert b.lost_reason is not None and "serial port lost" in b.lost_reason
        with pytest.raises(RadioError, match="serial port lost"):
            await b.send(b"x")
        assert b.stats.send_failures == 1
        # The others keep working.
        assert a.healthy and c.healthy
        await a.send(b"still here")
        assert await receive(c, 1) == [b"still here"]
        await b.close()
        assert not b.healthy
    assert no_radio_threads()
    # digi-xbee's reader logs one warning per failed read of a hung-up port until closed.
    assert not [r for r in caplog.records if "Serial exception" in r.getMessage()]


async def test_close_ends_frames_and_stops_every_thread(emu3: XBeeEmulator) -> None:
    async with radios(emu3) as (a, b, _):
        await a.send(b"one")
        received: list[bytes] = []
        first = asyncio.Event()

        async def consume() -> None:
            async for frame in b.frames():
                received.append(frame)
                first.set()

        consumer = asyncio.create_task(consume())
        await asyncio.wait_for(first.wait(), 5.0)
        await b.close()
        await asyncio.wait_for(consumer, 5.0)
        assert received == [b"one"]
        await b.close()  # idempotent
        with pytest.raises(RadioError, match="not open"):
            await b.send(b"after close")
        with pytest.raises(RadioError, match="closed"):
            await b.open()
    assert no_radio_threads()


async def test_send_before_open_and_double_open_are_errors(emu3: XBeeEmulator) -> None:
    radio = XBeeRadio(emu3.ports[0])
    assert not radio.healthy
    with pytest.raises(RadioError, match="not open"):
        await radio.send(b"x")
    await radio.open()
    try:
        with pytest.raises(RadioError, match="already open"):
            await radio.open()
    finally:
        await radio.close()


async def test_open_on_a_missing_port_names_it() -> None:
    radio = XBeeRadio("/dev/no-such-xbee")
    with pytest.raises(RadioError, match="/dev/no-such-xbee"):
        await radio.open()
    assert not radio.healthy


def test_from_url_parses_port_and_options() -> None:
    r = from_url("xbee:///dev/ttyUSB0?baud=57600&timeout=0.5")
    assert (r.port, r.baud, r.timeout_s) == ("/dev/ttyUSB0", 57600, 0.5)
    r = from_url("xbee:///dev/serial/by-id/usb-FTDI_X%20Y-if00")
    assert (r.port, r.baud) == ("/dev/serial/by-id/usb-FTDI_X Y-if00", 115200)
    assert from_url("xbee://COM3").port == "COM3"


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("udp://:47000", "scheme must be 'xbee'"),
        ("xbee://", "names no serial port"),
        ("xbee://dev/ttyUSB0", "three slashes"),
        ("xbee:///dev/ttyUSB0?baud=fast", "baud must be a positive integer"),
        ("xbee:///dev/ttyUSB0?baud=0", "baud must be a positive integer"),
        ("xbee:///dev/ttyUSB0?timeout=-1", "timeout must be a positive"),
        ("xbee:///dev/ttyUSB0?bauds=9600", "unknown option"),
        ("xbee:///dev/ttyUSB0?baud=9600&baud=1200", "given twice"),
        ("xbee:///dev/ttyUSB0#x", "fragment"),
    ],
)
def test_from_url_rejects_bad_urls(url: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        from_url(url)
