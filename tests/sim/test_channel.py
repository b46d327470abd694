"""The shared 802.15.4 channel of the simulator (issue 11): airtime, CSMA-CA, collisions."""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from swarm_agent.experiments.runner import run_scenario_file
from swarm_agent.sim.channel import (
    CCA_S,
    MAC_MAX_CSMA_BACKOFFS,
    TURNAROUND_S,
    UNIT_BACKOFF_S,
    SharedChannel,
    airtime_s,
)

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
FRAME = bytes(66)


class Clock:
    """A minimal discrete-event scheduler: the channel's ``now`` and ``call_later``."""

    def __init__(self) -> None:
        self.t = 0.0
        self._heap: list[tuple[float, int, Callable[..., None], tuple[Any, ...]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self.t

    def call_later(self, delay: float, fn: Callable[..., None], *args: Any) -> None:
        heapq.heappush(self._heap, (self.t + delay, next(self._seq), fn, args))

    def at(self, t: float, fn: Callable[..., None], *args: Any) -> None:
        heapq.heappush(self._heap, (t, next(self._seq), fn, args))

    def run(self) -> None:
        while self._heap:
            self.t, _, fn, args = heapq.heappop(self._heap)
            fn(*args)


class ScriptedRng:
    """Back-off draws from a script (then 0); the host jitter is off in these tests."""

    def __init__(self, slots: list[int] | None = None) -> None:
        self.slots = list(slots or [])

    def integers(self, low: int, high: int) -> int:
        value = self.slots.pop(0) if self.slots else 0
        assert low <= value < high, f"scripted back-off {value} outside [{low}, {high})"
        return value

    def uniform(self, low: float, high: float) -> float:
        return low


def make(
    positions: list[tuple[float, float, float]], rng: Any
) -> tuple[SharedChannel, Clock, list[tuple[float, bytes, list[int]]]]:
    clock = Clock()
    pos = np.array(positions, dtype=np.float64)
    got: list[tuple[float, bytes, list[int]]] = []
    channel = SharedChannel(
        len(positions),
        now=clock.now,
        call_later=clock.call_later,
        positions=lambda: pos,
        deliver=lambda frame, rx: got.append((clock.t, frame, rx)),
        rng=rng,
        range_m=100.0,
        host_jitter_s=0.0,
    )
    return channel, clock, got


def send(channel: SharedChannel, sender: int, receivers: list[int], frame: bytes = FRAME) -> None:
    channel.submit(sender, frame, np.array(receivers, dtype=np.intp), 0.001)


def test_airtime_from_the_802154_numbers() -> None:
    # 6 bytes PHY + 17 bytes MAC + 66 payload = 89 bytes at 32 µs a byte.
    assert airtime_s(66) == pytest.approx(89 * 8 / 250_000)
    assert airtime_s(66) == pytest.approx(2.848e-3)
    # With the mean initial back-off, the CCA and the turnaround: the 3–4 ms.
    per_frame = airtime_s(66) + 3.5 * UNIT_BACKOFF_S + CCA_S + TURNAROUND_S
    assert 4.0e-3 < per_frame < 4.5e-3
    assert airtime_s(110) == pytest.approx(133 * 8 / 250_000)
    with pytest.raises(ValueError, match=r"exceed the 802\.15\.4 maximum"):
        airtime_s(111)
    with pytest.raises(ValueError, match="payload_bytes"):
        airtime_s(-1)


def test_one_frame_is_delivered_after_its_airtime() -> None:
    channel, clock, got = make([(0, 0, 0), (30, 0, 0)], ScriptedRng([2]))
    send(channel, 0, [1])
    clock.run()
    on_air = 2 * UNIT_BACKOFF_S + CCA_S + TURNAROUND_S
    assert got == [(pytest.approx(on_air + airtime_s(66) + 0.001), FRAME, [1])]
    assert channel.stats.transmitted == 1
    assert channel.stats.access_delay_max_s == pytest.approx(on_air)


def test_two_senders_in_range_at_the_same_instant_collide() -> None:
    # Same back-off slot: both CCAs see a clear channel (the other is still turning
    # around), both transmit, the frames overlap everywhere.
    channel, clock, got = make([(0, 0, 0), (20, 0, 0), (10, 10, 0)], ScriptedRng([0, 0]))
    send(channel, 0, [1, 2])
    send(channel, 1, [0, 2])
    clock.run()
    assert got == []
    assert channel.stats.lost_collision == 2  # both frames at receiver 2
    assert channel.stats.lost_half_duplex == 2  # each sender was transmitting
    assert channel.stats.transmitted == 2
    # They overlapped entirely: the channel was busy for one airtime, not two.
    assert channel.stats.busy_s == pytest.approx(airtime_s(66))
    assert channel.stats.airtime_s == pytest.approx(2 * airtime_s(66))


def test_a_hidden_terminal_collides_at_the_receiver_in_the_middle() -> None:
    # Senders 160 m apart cannot hear each other; both reach the receiver in the middle.
    channel, clock, got = make([(-80, 0, 0), (80, 0, 0), (0, 0, 0)], ScriptedRng())
    send(channel, 0, [2])
    clock.at(0.001, send, channel, 1, [2])  # A is on air by then
    clock.run()
    assert channel.stats.cca_busy == 0  # B never sensed A
    assert channel.stats.lost_collision == 2
    assert got == []


def test_a_sender_in_range_defers_until_the_channel_is_clear() -> None:
    # B senses A on air, backs off (BE 4: 7 slots), finds the channel clear, sends.
    channel, clock, got = make([(-40, 0, 0), (40, 0, 0), (0, 0, 0)], ScriptedRng([0, 0, 7]))
    send(channel, 0, [2])
    clock.at(0.001, send, channel, 1, [2])
    clock.run()
    assert channel.stats.cca_busy == 1
    assert channel.stats.lost_collision == 0
    assert [rx for _, _, rx in got] == [[2], [2]]
    a_end = CCA_S + TURNAROUND_S + airtime_s(66)
    assert got[1][0] - 0.001 > a_end  # B's frame arrived after A's had ended
    assert channel.stats.busy_s == pytest.approx(2 * airtime_s(66))


def test_a_frame_that_exhausts_its_back_offs_is_dropped() -> None:
    # Zero back-offs: B's five CCAs all fall within A's airtime.
    channel, clock, got = make([(-40, 0, 0), (40, 0, 0), (0, 0, 0)], ScriptedRng())
    send(channel, 0, [2])
    clock.at(0.001, send, channel, 1, [2])
    clock.run()
    assert channel.stats.cca_busy == MAC_MAX_CSMA_BACKOFFS + 1
    assert channel.stats.lost_cca == 1
    assert channel.stats.transmitted == 1
    assert [rx for _, _, rx in got] == [[2]]


def test_a_radio_sends_its_frames_one_after_the_other() -> None:
    channel, clock, got = make([(0, 0, 0), (10, 0, 0)], ScriptedRng())
    send(channel, 0, [1], b"a" * 66)
    send(channel, 0, [1], b"b" * 66)
    clock.run()
    assert [f[:1] for _, f, _ in got] == [b"a", b"b"]
    assert channel.stats.lost_collision == channel.stats.lost_half_duplex == 0


def test_utilisation_is_reported() -> None:
    channel, clock, _ = make([(0, 0, 0), (10, 0, 0)], np.random.default_rng(1))
    for k in range(10):
        clock.at(0.1 * k, send, channel, k % 2, [1 - k % 2])
    clock.run()
    report = channel.stats.report(1.0)
    assert report["transmitted"] == 10
    assert report["channel_busy_share"] == pytest.approx(10 * airtime_s(66), rel=1e-6)
    assert report["airtime_share"] == report["channel_busy_share"]
    assert report["lost_collision"] == report["lost_cca"] == 0
    assert 0 < report["access_delay_mean_ms"] < 3


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="range_m"):
        make_bad(range_m=0.0)
    with pytest.raises(ValueError, match="host_jitter_s"):
        make_bad(host_jitter_s=-1.0)


def make_bad(**kw: Any) -> SharedChannel:
    return SharedChannel(
        2,
        now=lambda: 0.0,
        call_later=lambda *a: None,
        positions=lambda: np.zeros((2, 3)),
        deliver=lambda f, r: None,
        rng=np.random.default_rng(0),
        **kw,
    )


def test_a_simulated_run_reports_the_channel_and_is_deterministic() -> None:
    path = ROOT / "scenarios" / "ca4.toml"
    a = run_scenario_file(path, 3)
    b = run_scenario_file(path, 3)
    assert a == b
    radio = a["radio"]
    assert radio["channel"] == "shared"
    # 4 UAVs at 1 Hz, 2.85 ms each: about 1.1 % of the channel while they all fly.
    # Every frame got on air, but for the UAVs' last farewell (DONE) frames, which may
    # still wait for their 0–20 ms host delay when the run ends.
    assert radio["frames"] - 4 <= radio["transmitted"] <= radio["frames"]
    assert 0.005 < radio["channel_busy_share"] <= 4 * airtime_s(66) * 1.01
    # Few overlaps: the UAVs relay START and LAND within the same 50 ms (command relay),
    # and a frame and its relayed copies can collide at a receiver; FLOCAMs rarely do.
    assert radio["lost_cca"] == 0
    assert radio["lost_collision"] <= 0.02 * radio["delivered"]
    assert a["all_reached"]
