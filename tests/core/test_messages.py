"""Codec, authentication, replay protection and key-file format (SPEC §6)."""

from __future__ import annotations

import hashlib
import hmac
import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_agent.core import messages as m
from swarm_agent.core.messages import (
    FRAME_BYTES,
    MAX_FRAME_BYTES,
    REJECT_REASONS,
    TAG_BYTES,
    Command,
    Flocam,
    FrameVerifier,
    Keyring,
    MsgType,
    Rejected,
    Service,
    encode,
    keyfile_bytes,
    next_timestamp,
    parse_keyfile,
)

K1 = bytes(range(32))
K2 = bytes(range(100, 132))
RING = Keyring({1: K1})
NOW = 1_750_000_000.0  # a Unix time in 2025


def flocam(**kw: object) -> Flocam:
    base: dict[str, object] = dict(
        sender_id=7,
        message_id=1000,
        timestamp_s=NOW,
        lat_deg=47.3977419,
        lon_deg=8.5455938,
        alt_amsl_m=488.25,
        velocity_ned=(1.5, -2.25, 0.1),
        accel_ned=(0.2, 0.0, -0.3),
        goal_lat_deg=47.398,
        goal_lon_deg=8.546,
        flock=3,
        gps_hacc_m=0.63,
        mission_state=4,
    )
    base.update(kw)
    return Flocam(**base)  # type: ignore[arg-type]


def service(**kw: object) -> Service:
    base: dict[str, object] = dict(
        sender_id=0, message_id=5, timestamp_s=NOW, command=Command.START, target_id=0
    )
    base.update(kw)
    return Service(**base)  # type: ignore[arg-type]


def retag(body: bytes, key: bytes = K1) -> bytes:
    """A frame with a valid tag over ``body`` (to reach the checks after the tag)."""
    return body + hmac.new(key, body, hashlib.sha256).digest()[:TAG_BYTES]


# --- sizes --------------------------------------------------------------------


def test_frame_sizes_fit_one_xbee_frame() -> None:
    assert FRAME_BYTES[MsgType.FLOCAM] == 66
    assert FRAME_BYTES[MsgType.SERVICE] == 31
    assert MAX_FRAME_BYTES == 66 <= 100
    assert len(encode(flocam(), RING)) == 66
    assert len(encode(service(), RING)) == 31


def test_header_layout_is_fixed_little_endian() -> None:
    frame = encode(flocam(sender_id=0x0102, message_id=0x03040506), Keyring({9: K1}))
    assert frame[0] == m.MAGIC and frame[1] == m.VERSION
    assert frame[2] == MsgType.FLOCAM and frame[3] == 9
    assert frame[4:6] == b"\x02\x01"
    assert frame[6:10] == b"\x06\x05\x04\x03"
    units = int.from_bytes(frame[10:16], "little")
    assert units == round((NOW - m.EPOCH_UNIX_S) * 100_000)
    lat, lon = struct.unpack_from("<ii", frame, 16)
    assert (lat, lon) == (473977419, 85455938)


# --- round trip -----------------------------------------------------------------

lat = st.floats(-90, 90)
lon = st.floats(-180, 180)
comp = st.floats(-327.67, 327.67)
vec = st.tuples(comp, comp, comp)
ts = st.floats(m.EPOCH_UNIX_S, m.EPOCH_UNIX_S + 2.5e9)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)


@st.composite
def flocams(draw: st.DrawFn) -> Flocam:
    has_goal = draw(st.booleans())
    return Flocam(
        sender_id=draw(u16),
        message_id=draw(u32),
        timestamp_s=draw(ts),
        lat_deg=draw(lat),
        lon_deg=draw(lon),
        alt_amsl_m=draw(st.floats(-1000, 100_000)),
        velocity_ned=draw(vec),
        accel_ned=draw(vec),
        goal_lat_deg=draw(lat) if has_goal else None,
        goal_lon_deg=draw(lon) if has_goal else None,
        flock=draw(u16),
        gps_hacc_m=draw(st.floats(0, 655.35)),
        mission_state=draw(st.integers(0, 255)),
        alarm_cause=draw(st.integers(0, 15)),
    )


def fresh_accept(frame: bytes, ring: Keyring = RING) -> Flocam | Service | Rejected:
    """Accept with a new verifier whose clock is the frame's own timestamp."""
    t = m.EPOCH_UNIX_S + int.from_bytes(frame[10:16], "little") / 100_000
    return FrameVerifier(ring).accept(frame, t)


@settings(max_examples=300)
@given(flocams())
def test_flocam_round_trip(msg: Flocam) -> None:
    frame = encode(msg, RING)
    out = fresh_accept(frame)
    assert isinstance(out, Flocam)
    assert (out.sender_id, out.message_id, out.flock, out.mission_state) == (
        msg.sender_id,
        msg.message_id,
        msg.flock,
        msg.mission_state,
    )
    assert out.timestamp_s == pytest.approx(msg.timestamp_s, abs=5e-6 + 1e-6)
    assert out.lat_deg == pytest.approx(msg.lat_deg, abs=0.5e-7 + 1e-12)
    assert out.lon_deg == pytest.approx(msg.lon_deg, abs=0.5e-7 + 1e-12)
    assert out.alt_amsl_m == pytest.approx(msg.alt_amsl_m, abs=0.005 + 1e-9)
    for a, b in zip(
        out.velocity_ned + out.accel_ned, msg.velocity_ned + msg.accel_ned, strict=True
    ):
        assert a == pytest.approx(b, abs=0.005 + 1e-9)
    assert out.gps_hacc_m == pytest.approx(msg.gps_hacc_m, abs=0.005 + 1e-9)
    assert out.has_goal == msg.has_goal
    if msg.goal_lat_deg is not None:
        assert out.goal_lat_deg == pytest.approx(msg.goal_lat_deg, abs=0.5e-7 + 1e-12)
        assert out.goal_lon_deg == pytest.approx(msg.goal_lon_deg, abs=0.5e-7 + 1e-12)
    # Quantisation is idempotent: the decoded message encodes to the same bytes.
    assert encode(out, RING) == frame


@given(
    sender=u16,
    message_id=u32,
    t=ts,
    command=st.sampled_from(list(Command)),
    target=u16,
)
def test_service_round_trip(
    sender: int, message_id: int, t: float, command: Command, target: int
) -> None:
    msg = Service(sender, message_id, t, command, target)
    frame = encode(msg, RING)
    out = fresh_accept(frame)
    assert isinstance(out, Service)
    assert (out.sender_id, out.message_id, out.command, out.target_id) == (
        sender,
        message_id,
        command,
        target,
    )
    assert encode(out, RING) == frame


def test_flocam_saturates_velocity_accel_and_accuracy() -> None:
    msg = flocam(velocity_ned=(400.0, -400.0, 0.0), accel_ned=(1e6, 0, 0), gps_hacc_m=float("inf"))
    out = fresh_accept(encode(msg, RING))
    assert isinstance(out, Flocam)
    assert out.velocity_ned == (327.67, -327.67, 0.0)
    assert out.accel_ned[0] == 327.67
    assert out.gps_hacc_m == 655.35
    nan = fresh_accept(encode(flocam(gps_hacc_m=float("nan")), RING))
    assert isinstance(nan, Flocam) and nan.gps_hacc_m == 655.35


@pytest.mark.parametrize(
    ("kw", "text"),
    [
        ({"lat_deg": 90.5}, "latitude"),
        ({"lon_deg": -181.0}, "longitude"),
        ({"lat_deg": float("nan")}, "latitude"),
        ({"goal_lat_deg": None}, "both"),
        ({"goal_lon_deg": 200.0}, "goal longitude"),
        ({"sender_id": 70000}, "sender_id"),
        ({"message_id": -1}, "message_id"),
        ({"timestamp_s": 1000.0}, "after 2015"),
        ({"timestamp_s": float("inf")}, "timestamp_s"),
        ({"velocity_ned": (0.0, float("nan"), 0.0)}, "velocity_ned"),
        ({"alt_amsl_m": 3e7}, "alt_amsl_m"),
        ({"flock": 65536}, "flock"),
        ({"gps_hacc_m": -1.0}, "gps_hacc_m"),
        ({"mission_state": 256}, "mission_state"),
        ({"alarm_cause": 16}, "alarm_cause"),
    ],
)
def test_flocam_refuses_bad_values(kw: dict[str, object], text: str) -> None:
    with pytest.raises(ValueError, match=text):
        flocam(**kw)


def test_service_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="command"):
        service(command=3)
    with pytest.raises(ValueError, match="target_id"):
        service(target_id=-1)


# --- every rejection reason -------------------------------------------------------


def test_rejection_reasons() -> None:
    v = FrameVerifier(Keyring({1: K1, 2: K2}, send_key_id=1))
    good = encode(flocam(), RING)
    body = good[:-TAG_BYTES]

    def reason(frame: bytes, now: float = NOW) -> str:
        out = v.accept(frame, now)
        assert isinstance(out, Rejected), out
        return out.reason

    assert reason(b"") == "truncated"
    assert reason(good[:15]) == "truncated"
    assert reason(good[:-1]) == "truncated"
    assert reason(b"\x00" + good[1:]) == "bad_magic"
    assert reason(good[:1] + b"\x02" + good[2:]) == "bad_version"
    assert reason(good[:2] + b"\x09" + good[3:]) == "bad_type"
    assert reason(good + b"\x00") == "bad_length"
    assert reason(good[:3] + b"\x05" + good[4:]) == "unknown_key"
    assert reason(encode(flocam(), Keyring({2: K1}))) == "bad_tag"  # right id, wrong key
    flipped = bytearray(good)
    flipped[20] ^= 0x01
    assert reason(bytes(flipped)) == "bad_tag"
    assert reason(good[:-1] + bytes([good[-1] ^ 0x80])) == "bad_tag"
    # Values only a key holder could send, caught after the tag.
    bad_lat = body[:16] + struct.pack("<i", 900_000_001) + body[20:]
    assert reason(retag(bad_lat)) == "bad_value"
    bad_flags = bytearray(body)
    bad_flags[16 + 32] = 0x81  # flags byte: reserved bit set
    assert reason(retag(bytes(bad_flags))) == "bad_value"
    bad_cmd = encode(service(), RING)[:-TAG_BYTES]
    assert reason(retag(bad_cmd[:16] + b"\x09" + bad_cmd[17:])) == "bad_value"
    # Timing.
    assert reason(encode(flocam(timestamp_s=NOW - 61), RING)) == "stale"
    assert reason(encode(flocam(timestamp_s=NOW + 61), RING)) == "future"
    assert isinstance(v.accept(good, NOW), Flocam)
    assert reason(good) == "replay"
    assert reason(encode(flocam(message_id=1001), RING)) == "replay"  # same timestamp
    assert set(v.counts) == set(REJECT_REASONS)
    assert all(v.counts[r] >= 1 for r in REJECT_REASONS), v.counts
    assert v.accepted == 1


def test_goal_coordinates_without_flag_are_bad_value() -> None:
    body = bytearray(encode(flocam(), RING)[:-TAG_BYTES])
    body[16 + 32] = 0  # clear has-goal, goal lat/lon stay non-zero
    out = fresh_accept(retag(bytes(body)))
    assert isinstance(out, Rejected) and out.reason == "bad_value"


def test_extreme_altitude_from_wire_is_bad_value_not_an_exception() -> None:
    body = bytearray(encode(flocam(), RING)[:-TAG_BYTES])
    body[24:28] = struct.pack("<i", -(2**31))
    out = fresh_accept(retag(bytes(body)))
    assert isinstance(out, Rejected) and out.reason == "bad_value"


def test_replay_is_per_sender_and_type() -> None:
    v = FrameVerifier(RING)
    assert isinstance(v.accept(encode(flocam(sender_id=1), RING), NOW), Flocam)
    # Same timestamp from another sender, and a service from the same sender: fine.
    assert isinstance(v.accept(encode(flocam(sender_id=2), RING), NOW), Flocam)
    assert isinstance(v.accept(encode(service(sender_id=1), RING), NOW), Service)
    older = v.accept(encode(flocam(sender_id=1, timestamp_s=NOW - 1), RING), NOW)
    assert isinstance(older, Rejected) and older.reason == "replay" and older.sender_id == 1
    newer = v.accept(encode(flocam(sender_id=1, timestamp_s=NOW + 0.00001), RING), NOW)
    assert isinstance(newer, Flocam)


def test_rejected_frames_do_not_advance_replay_state() -> None:
    v = FrameVerifier(RING)
    forged = encode(flocam(timestamp_s=NOW + 10), Keyring({1: K2}))
    assert isinstance(v.accept(forged, NOW), Rejected)
    assert isinstance(v.accept(encode(flocam(), RING), NOW), Flocam)


def test_windows_are_configurable() -> None:
    v = FrameVerifier(RING, stale_s=5.0, future_s=1.0)
    assert v.accept(encode(flocam(timestamp_s=NOW - 6), RING), NOW) == Rejected(
        "stale", 7, "6.000 s old"
    )
    out = v.accept(encode(flocam(timestamp_s=NOW + 2), RING), NOW)
    assert isinstance(out, Rejected) and out.reason == "future"
    assert isinstance(v.accept(encode(flocam(timestamp_s=NOW + 0.5), RING), NOW), Flocam)
    with pytest.raises(ValueError, match="stale_s"):
        FrameVerifier(RING, stale_s=0)


def test_key_rotation_accepts_old_and_new_keys() -> None:
    old = Keyring({1: K1})
    new = old.with_key(2, K2)
    assert new.send_key_id == 2
    v = FrameVerifier(new)
    assert isinstance(v.accept(encode(flocam(sender_id=1), old), NOW), Flocam)
    assert isinstance(v.accept(encode(flocam(sender_id=2), new), NOW), Flocam)
    assert encode(flocam(), new)[3] == 2
    # Once the old key is retired, its frames are refused.
    v.keyring = new.without_key(1)
    out = v.accept(encode(flocam(sender_id=3), old), NOW)
    assert isinstance(out, Rejected) and out.reason == "unknown_key"


# --- never raises -------------------------------------------------------------------


def test_fuzz_random_and_mutated_frames_never_raise_and_are_counted() -> None:
    rng = random.Random(1234)
    ring = Keyring({1: K1})
    v = FrameVerifier(ring)
    seeds = [encode(flocam(message_id=i, timestamp_s=NOW + i * 1e-3), ring) for i in range(20)]
    seeds += [encode(service(message_id=i, timestamp_s=NOW + i * 1e-3), ring) for i in range(20)]
    accepted = 0
    n = 4000
    for i in range(n):
        kind = i % 4
        if kind == 0:  # random bytes of random length
            frame = rng.randbytes(rng.randrange(0, 120))
        elif kind == 1:  # a valid header start, random rest
            frame = bytes([m.MAGIC, m.VERSION, rng.choice([1, 2, 3])]) + rng.randbytes(
                rng.randrange(0, 80)
            )
        elif kind == 2:  # bit flips in a good frame
            flipped = bytearray(rng.choice(seeds))
            for _ in range(rng.randrange(1, 4)):
                flipped[rng.randrange(len(flipped))] ^= 1 << rng.randrange(8)
            frame = bytes(flipped)
        else:  # truncated / extended good frames
            b = rng.choice(seeds)
            frame = b[: rng.randrange(len(b))] if rng.random() < 0.5 else b + rng.randbytes(3)
        out = v.accept(frame, NOW)
        if isinstance(out, Rejected):
            assert out.reason in REJECT_REASONS
        else:
            assert frame in seeds  # only an unmutated frame (bit flipped back) gets through
            accepted += 1
    assert accepted <= len(seeds)
    assert sum(v.counts.values()) + accepted == n
    assert v.counts["bad_tag"] > 0 and v.counts["bad_magic"] > 0 and v.counts["truncated"] > 0


@given(st.binary(max_size=120))
def test_accept_never_raises(frame: bytes) -> None:
    out = FrameVerifier(RING).accept(frame, NOW)
    assert isinstance(out, Rejected)


def test_accept_takes_bytearray_and_memoryview() -> None:
    good = encode(flocam(), RING)
    assert isinstance(FrameVerifier(RING).accept(bytearray(good), NOW), Flocam)
    assert isinstance(FrameVerifier(RING).accept(memoryview(good), NOW), Flocam)


# --- timestamps ------------------------------------------------------------------


def test_next_timestamp_is_strictly_newer_on_the_wire() -> None:
    assert next_timestamp(None, NOW) == NOW
    assert next_timestamp(NOW - 1, NOW) == NOW
    stepped_back = next_timestamp(NOW, NOW - 5)  # wall clock stepped back
    a = encode(flocam(timestamp_s=NOW), RING)
    b = encode(flocam(timestamp_s=stepped_back), RING)
    assert int.from_bytes(b[10:16], "little") == int.from_bytes(a[10:16], "little") + 1
    v = FrameVerifier(RING)
    assert isinstance(v.accept(a, NOW), Flocam)
    assert isinstance(v.accept(b, NOW), Flocam)


# --- keyring and key file ------------------------------------------------------------


def test_keyring_validation_and_repr_hides_keys() -> None:
    with pytest.raises(ValueError, match="32 bytes"):
        Keyring({1: b"short"})
    with pytest.raises(ValueError, match="0…255"):
        Keyring({256: K1})
    with pytest.raises(ValueError, match="send_key_id is required"):
        Keyring({1: K1, 2: K2})
    with pytest.raises(ValueError, match="not in the keyring"):
        Keyring({1: K1}, send_key_id=2)
    with pytest.raises(ValueError, match="at least one"):
        Keyring({})
    with pytest.raises(ValueError, match="send key"):
        Keyring({1: K1}).without_key(1)
    ring = Keyring({1: K1, 2: K2}, send_key_id=2)
    assert K1.hex() not in repr(ring) and "send_key_id=2" in repr(ring)
    assert list(ring) == [1, 2] and len(ring) == 2 and ring.key(3) is None


def test_keyfile_round_trip() -> None:
    ring = Keyring({1: K1, 7: K2}, send_key_id=7)
    text = keyfile_bytes(ring).decode()
    assert text.startswith("swarm-agent-keys v1\n")
    assert f"7 {K2.hex()}" in text and "send 7" in text
    assert parse_keyfile(text) == ring


def test_keyfile_single_key_needs_no_send_line() -> None:
    assert parse_keyfile(f"# hi\nswarm-agent-keys v1\n\n3 {K1.hex()}\n") == Keyring({3: K1})


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ("", "empty key file"),
        ("hello\n", "line 1: not a key file"),
        ("swarm-agent-keys v1\n", "no keys"),
        (f"swarm-agent-keys v1\n1 {K1.hex()}\n2 {K2.hex()}\n", "no 'send ID'"),
        (f"swarm-agent-keys v1\nsend 3\n1 {K1.hex()}\n", "send key id 3"),
        (f"swarm-agent-keys v1\n1 {K1.hex()}\n1 {K2.hex()}\n", "line 3: key id 1 appears twice"),
        ("swarm-agent-keys v1\n1 abcd\n", "line 2: key 1 has 2 bytes"),
        ("swarm-agent-keys v1\n1 zz\n", "line 2: key 1 is not hexadecimal"),
        (f"swarm-agent-keys v1\n300 {K1.hex()}\n", "line 2: key id must be"),
        (f"swarm-agent-keys v1\n1 {K1.hex()} extra\n", "line 2: expected"),
        (f"swarm-agent-keys v1\nsend 1\nsend 1\n1 {K1.hex()}\n", "line 3: second 'send'"),
    ],
)
def test_parse_keyfile_errors_name_the_problem(text: str, error: str) -> None:
    with pytest.raises(ValueError, match=error):
        parse_keyfile(text)


def test_alarm_cause_travels_in_the_flags_and_names_the_reason() -> None:
    from swarm_agent.core.mission import AlarmCause, alarm_cause

    assert alarm_cause("vehicle link lost") is AlarmCause.LINK
    assert alarm_cause("telemetry stale (1.20 s)") is AlarmCause.TELEMETRY
    assert alarm_cause("flight mode changed to HOLD (pilot took over?)") is AlarmCause.PILOT
    assert alarm_cause("task receive died: RuntimeError()") is AlarmCause.TASK
    assert alarm_cause("something new") is AlarmCause.OTHER
    assert alarm_cause(None) is AlarmCause.NONE
    msg = flocam(mission_state=7, alarm_cause=int(AlarmCause.GEOFENCE))
    got = fresh_accept(encode(msg, RING))
    assert isinstance(got, Flocam) and got.alarm_cause == AlarmCause.GEOFENCE


# --- the relayable SERVICE frame (command relay) ----------------------------------


def test_relayable_service_layout_round_trip_and_relay_copy() -> None:
    svc = service(command=Command.LAND, target_id=12, hop_limit=3)
    frame = encode(svc, RING)
    assert len(frame) == m.SERVICE_RELAY_FRAME_BYTES == 33 <= MAX_FRAME_BYTES
    assert frame[16:20] == struct.pack("<BHB", Command.LAND, 12, 3)  # the signed payload
    assert frame[-1] == 0  # the hop count, after the tag
    assert frame[20:32] == hmac.new(K1, frame[:20], hashlib.sha256).digest()[:TAG_BYTES]
    out = fresh_accept(frame)
    assert out == svc and isinstance(out, Service) and out.relayable
    copies = [frame]
    while (c := m.relay_copy(copies[-1], fresh_accept(copies[-1]))) is not None:  # type: ignore[arg-type]
        assert c[:-1] == frame[:-1]  # the original bytes: the base station's tag holds
        copies.append(c)
    assert [c[-1] for c in copies] == [0, 1, 2, 3]  # relayed three times, no more
    last = fresh_accept(copies[-1])
    assert isinstance(last, Service) and last.hops == 3 and not last.relayable
    # The 31-byte frame (hop limit 0) is accepted as before and never relayed.
    legacy = encode(service(), RING)
    assert len(legacy) == 31
    got = fresh_accept(legacy)
    assert isinstance(got, Service) and got.hop_limit == 0
    assert m.relay_copy(legacy, got) is None


def test_relayable_service_bad_hop_fields_are_refused() -> None:
    frame = encode(service(hop_limit=2), RING)
    assert fresh_accept(frame[:-1] + b"\x03") == Rejected(
        "bad_value", 0, "hop count 3 above the hop limit 2"
    )
    # The hop limit is signed: changing it breaks the tag.
    altered = bytearray(frame)
    altered[19] = 200
    assert isinstance(r := fresh_accept(bytes(altered)), Rejected) and r.reason == "bad_tag"
    # A validly tagged relayable frame with a hop limit of 0 is malformed.
    body = frame[:19] + b"\x00"
    zero = fresh_accept(retag(body) + b"\x00")
    assert isinstance(zero, Rejected) and zero.reason == "bad_value"
    # 32 bytes is neither the 31-byte nor the 33-byte frame.
    assert isinstance(r := fresh_accept(encode(service(), RING) + b"\x00"), Rejected)
    assert r.reason == "bad_length"
    assert isinstance(r := fresh_accept(frame + b"\x00"), Rejected) and r.reason == "bad_length"
    with pytest.raises(ValueError, match="hops"):
        service(hop_limit=1, hops=2)
    with pytest.raises(ValueError, match="hop_limit"):
        service(hop_limit=256)
