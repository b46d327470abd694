"""One broadcast, many receivers: opening a frame is shared (memoised), but every
verifier keeps its own replay state, counters and key ring."""

from __future__ import annotations

from swarm_agent.core.messages import Flocam, FrameVerifier, Keyring, Rejected, encode

K1 = bytes(range(32))
K2 = bytes(range(100, 132))
NOW = 1_750_000_000.0


def frame(message_id: int = 1, timestamp_s: float = NOW, ring: Keyring | None = None) -> bytes:
    msg = Flocam(
        sender_id=7,
        message_id=message_id,
        timestamp_s=timestamp_s,
        lat_deg=47.3977419,
        lon_deg=8.5455938,
        alt_amsl_m=488.25,
    )
    return encode(msg, ring or Keyring({1: K1}))


def test_every_receiver_accepts_a_broadcast_once() -> None:
    ring = Keyring({1: K1})
    data = frame(ring=ring)
    receivers = [FrameVerifier(ring) for _ in range(5)]
    first = [v.accept(data, NOW) for v in receivers]
    assert all(isinstance(out, Flocam) and out.message_id == 1 for out in first)
    again = [v.accept(bytearray(data), NOW) for v in receivers]
    assert all(isinstance(out, Rejected) and out.reason == "replay" for out in again)
    assert [v.counts["replay"] for v in receivers] == [1] * 5
    assert [v.accepted for v in receivers] == [1] * 5


def test_staleness_is_judged_by_each_receivers_clock() -> None:
    ring = Keyring({1: K1})
    data = frame(ring=ring)
    assert isinstance(FrameVerifier(ring).accept(data, NOW + 1.0), Flocam)
    late = FrameVerifier(ring).accept(data, NOW + 120.0)
    assert isinstance(late, Rejected) and late.reason == "stale"


def test_a_frame_opened_under_one_key_ring_is_not_trusted_under_another() -> None:
    data = frame(ring=Keyring({1: K1}))
    assert isinstance(FrameVerifier(Keyring({1: K1})).accept(data, NOW), Flocam)
    other = FrameVerifier(Keyring({1: K2})).accept(data, NOW)
    assert isinstance(other, Rejected) and other.reason == "bad_tag"
    tampered = bytearray(data)
    tampered[20] ^= 1
    out = FrameVerifier(Keyring({1: K1})).accept(bytes(tampered), NOW)
    assert isinstance(out, Rejected) and out.reason == "bad_tag"
