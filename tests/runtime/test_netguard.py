"""Rejected frames are summed up, never logged one by one; the summary's size does not
grow with the input rate."""

from __future__ import annotations

import json
import os

from swarm_agent.core import messages as msg
from swarm_agent.radios.base import RadioStats
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.radios.udp import UdpBroadcastRadio
from swarm_agent.runtime.netguard import (
    FLEET_FRAME_FILTER,
    MAX_TRACKED_SOURCES,
    TOP_SOURCES,
    RejectionSummary,
    install_frame_filter,
)

KEYRING = msg.Keyring({1: bytes(range(32))})


def test_the_fleet_filter_passes_every_frame_the_fleet_sends_and_not_junk() -> None:
    f = msg.Flocam(3, 1, 1.8e9, 50.0, 10.0, 500.0)
    s = msg.Service(0, 1, 1.8e9, msg.Command.START)
    for frame in (msg.encode(f, KEYRING), msg.encode(s, KEYRING)):
        assert FLEET_FRAME_FILTER.passes(frame)
    assert not FLEET_FRAME_FILTER.passes(os.urandom(66)[:1] + b"\x00" + bytes(64))
    assert not FLEET_FRAME_FILTER.passes(msg.encode(f, KEYRING)[:-1])


def test_install_only_where_the_radio_takes_a_filter() -> None:
    udp = UdpBroadcastRadio(47000, "127.255.255.255")
    assert install_frame_filter(udp) and udp.frame_filter is FLEET_FRAME_FILTER
    assert not install_frame_filter(MemoryRadio(MemoryMedium(), 1))


def test_a_hundred_thousand_rejections_make_one_small_record() -> None:
    verifier = msg.FrameVerifier(KEYRING)
    stats = RadioStats(kernel_dropped=0)
    summary = RejectionSummary(verifier, stats, start_s=0.0)
    for k in range(100_000):
        # A flood with a different (spoofed) sender id in every frame.
        body = bytes((0xA7, 1, 1, 1)) + (k % 65536).to_bytes(2, "little") + bytes(48)
        rejected = verifier.accept(body + bytes(12), 1.8e9)
        assert isinstance(rejected, msg.Rejected)
        summary.note(rejected)
    stats.drop("oversize", 7)
    stats.drop("own", 3)
    stats.kernel_dropped = 5000
    assert summary.summary(0.5) is None  # not yet a second
    rec = summary.summary(1.0)
    assert rec is not None
    assert rec["rejected"] == {"bad_tag": 100_000}
    assert rec["radio_dropped"] == {"oversize": 7}  # our own frames are not news
    assert rec["kernel_dropped"] == 5000
    assert rec["refused"] == 105_007 and rec["rate_per_s"] == 105_007.0
    assert len(rec["top_senders"]) == TOP_SOURCES
    assert len(json.dumps(rec)) < 400
    assert len(summary._sources) == 0  # reset for the next window
    # Quiet again: no record.
    assert summary.summary(2.5) is None
    # The tally of senders is bounded too.
    for k in range(10 * MAX_TRACKED_SOURCES):
        summary.note(msg.Rejected("bad_tag", k))
    assert len(summary._sources) <= MAX_TRACKED_SOURCES + 1
