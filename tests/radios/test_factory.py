"""Radio URLs → radios, and clear errors for bad URLs."""

from __future__ import annotations

import sys

import pytest

from swarm_agent.radios.base import RadioError
from swarm_agent.radios.factory import open_radio
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.radios.udp import UdpBroadcastRadio, UdpMulticastRadio


def test_mem_radios_share_a_named_medium() -> None:
    media: dict[str, MemoryMedium] = {}
    a = open_radio("mem://air?loss=0.1&latency=0.02&seed=5", node_id=1, mem_media=media)
    b = open_radio("mem://air", node_id=2, mem_media=media)
    c = open_radio("mem://other", node_id=3, mem_media=media)
    assert isinstance(a, MemoryRadio) and isinstance(b, MemoryRadio) and isinstance(c, MemoryRadio)
    assert a.medium is b.medium is media["air"] and c.medium is media["other"]
    assert media["air"].loss == 0.1 and media["air"].latency_s == 0.02
    assert (a.node_id, b.node_id) == (1, 2)


def test_udp_broadcast_urls() -> None:
    r = open_radio("udp-broadcast://:47000", node_id=1)
    assert isinstance(r, UdpBroadcastRadio)
    assert (r.addr, r.port, r.max_frame_bytes, r.iface) == ("255.255.255.255", 47000, 100, None)
    r = open_radio("udp-broadcast://127.255.255.255:47001?mtu=200&iface=127.0.0.1", node_id=1)
    assert isinstance(r, UdpBroadcastRadio)
    assert (r.addr, r.port, r.max_frame_bytes, r.iface) == (
        "127.255.255.255",
        47001,
        200,
        "127.0.0.1",
    )


def test_udp_multicast_url() -> None:
    r = open_radio("udp-multicast://239.255.47.1:47002?ttl=2&iface=127.0.0.1", node_id=1)
    assert isinstance(r, UdpMulticastRadio)
    assert (r.addr, r.port, r.ttl, r.iface) == ("239.255.47.1", 47002, 2, "127.0.0.1")


@pytest.mark.parametrize(
    ("url", "error"),
    [
        ("tcp://x:1", "unknown scheme 'tcp'"),
        ("47000", "unknown scheme ''"),
        ("udp-broadcast://127.255.255.255", "a port is required"),
        ("udp-broadcast://:99999", "bad port"),
        ("udp-broadcast://:47000?mtu=big", "mtu='big' is not a int"),
        ("udp-broadcast://:47000?mtu=0", "mtu must be"),
        ("udp-broadcast://:47000?colour=red", "unknown option 'colour'"),
        ("udp-broadcast://:47000?mtu=1&mtu=2", "given twice"),
        ("udp-broadcast://:47000/path", "unexpected path"),
        ("udp-broadcast://host.example:47000", "must be an IPv4 address"),
        ("udp-multicast://:47000", "an address is required"),
        ("udp-multicast://10.1.1.1:47000", "224.0.0.0/4"),
        ("udp-multicast://239.1.1.1:47000?ttl=-1", "ttl must be"),
        ("mem://", "expected mem://NAME"),
        ("mem://air?loss=2", "loss must be"),
        ("mem://air?speed=1", "unknown option 'speed'"),
    ],
)
def test_bad_urls_name_the_url_and_the_problem(url: str, error: str) -> None:
    with pytest.raises(ValueError) as info:
        open_radio(url, node_id=1, mem_media={})
    assert repr(url) in str(info.value) and error in str(info.value)


def test_mem_without_media_is_refused() -> None:
    with pytest.raises(ValueError, match="only exist inside one process"):
        open_radio("mem://air", node_id=1)


def test_mem_options_only_once() -> None:
    media: dict[str, MemoryMedium] = {}
    open_radio("mem://air", node_id=1, mem_media=media)
    with pytest.raises(ValueError, match="already exists"):
        open_radio("mem://air?loss=0.5", node_id=2, mem_media=media)


def test_xbee_missing_is_a_radio_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "swarm_agent.radios.xbee", None)  # import fails
    with pytest.raises(RadioError, match="xbee support not available"):
        open_radio("xbee:///dev/ttyUSB0?baud=115200", node_id=1)


def test_xbee_url_is_handed_to_the_xbee_module() -> None:
    pytest.importorskip("digi.xbee")
    r = open_radio("xbee:///dev/ttyUSB0?baud=115200", node_id=1)
    assert type(r).__name__ == "XBeeRadio" and not r.healthy  # constructed, not opened
    with pytest.raises(ValueError, match="no serial port"):
        open_radio("xbee://", node_id=1)
