"""Wire format of the fleet's two messages (SPEC §6): a versioned, fixed-layout,
little-endian binary codec with HMAC-SHA256 authentication, and the receiver-side
verifier (pure: the caller passes ``now_wall_s``). More in docs/modules.md."""

from __future__ import annotations

import functools
import hashlib
import hmac
import math
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from enum import IntEnum
from types import MappingProxyType
from typing import Final, Literal, get_args

from swarm_agent.core.neighbours import Vec3

MAGIC: Final = 0xA7
VERSION: Final = 1
EPOCH_UNIX_S: Final = 1_420_070_400
"""2015-01-01T00:00:00Z as Unix time: the zero of the wire timestamp."""
TIMESTAMP_UNITS_PER_S: Final = 100_000
"""The wire timestamp counts 10 µs units."""
_TS_MAX: Final = (1 << 48) - 1
TAG_BYTES: Final = 12
KEY_BYTES: Final = 32

_HEADER = struct.Struct("<BBBBHI6s")
_FLOCAM = struct.Struct("<iiihhhhhhiiBHHB")
_SERVICE = struct.Struct("<BH")
_SERVICE_RELAY = struct.Struct("<BHB")
HEADER_BYTES: Final = _HEADER.size


class MsgType(IntEnum):
    """Message type byte."""

    FLOCAM = 1
    SERVICE = 2


class Command(IntEnum):
    """Service commands from the base station."""

    START = 1
    STOP = 2
    LAND = 3


_PAYLOAD_BYTES: Final[dict[MsgType, int]] = {
    MsgType.FLOCAM: _FLOCAM.size,
    MsgType.SERVICE: _SERVICE.size,
}
FRAME_BYTES: Final[dict[MsgType, int]] = {
    t: HEADER_BYTES + n + TAG_BYTES for t, n in _PAYLOAD_BYTES.items()
}
"""Exact size of a frame of each type."""
SERVICE_RELAY_FRAME_BYTES: Final = HEADER_BYTES + _SERVICE_RELAY.size + TAG_BYTES + 1
"""Size of a relayable SERVICE frame (hop limit signed, hop count after the tag)."""
FRAME_SIZES: Final = frozenset((*FRAME_BYTES.values(), SERVICE_RELAY_FRAME_BYTES))
"""Every length a valid frame can have."""
MAX_FRAME_BYTES: Final = max(FRAME_SIZES)
assert MAX_FRAME_BYTES <= 100, "a frame must fit one XBee 802.15.4 payload"
FRAME_PREFIX: Final = bytes((MAGIC, VERSION))
"""The first bytes of every frame: what a radio may filter on before any cryptography."""
_FRAME_LENGTHS: Final = FRAME_SIZES

RejectReason = Literal[
    "truncated",
    "bad_magic",
    "bad_version",
    "bad_type",
    "bad_length",
    "unknown_key",
    "bad_tag",
    "bad_value",
    "stale",
    "future",
    "replay",
]
REJECT_REASONS: Final[tuple[RejectReason, ...]] = get_args(RejectReason)

_I16_MAX: Final = 32767
_U16_MAX: Final = 0xFFFF
_U32_MAX: Final = 0xFFFFFFFF
_I32_MAX: Final = 0x7FFFFFFF
_FLAG_HAS_GOAL: Final = 0x01
#: Bits 1–4 of the FLOCAM flags carry the alarm cause; bits 5–7 are reserved (zero).
_CAUSE_SHIFT: Final = 1
_CAUSE_MAX: Final = 0x0F
_FLAGS_KNOWN: Final = _FLAG_HAS_GOAL | (_CAUSE_MAX << _CAUSE_SHIFT)
_E7: Final = 10_000_000


def _check_int(name: str, value: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= hi:
        raise ValueError(f"{name} must be an integer 0…{hi}, got {value!r}")


def _check_header(sender_id: int, message_id: int, timestamp_s: float) -> None:
    _check_int("sender_id", sender_id, _U16_MAX)
    _check_int("message_id", message_id, _U32_MAX)
    if not math.isfinite(timestamp_s):
        raise ValueError(f"timestamp_s must be finite, got {timestamp_s}")
    units = round((timestamp_s - EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S)
    if not 0 <= units <= _TS_MAX:
        raise ValueError(
            f"timestamp_s={timestamp_s} is outside the wire range: it must be Unix time "
            f"(seconds) after 2015-01-01 (>= {EPOCH_UNIX_S})"
        )


def _check_latlon(what: str, lat: float, lon: float) -> None:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise ValueError(f"{what} latitude must be within −90…90 degrees, got {lat}")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise ValueError(f"{what} longitude must be within −180…180 degrees, got {lon}")


def _check_vec(name: str, v: Vec3) -> None:
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be three finite numbers (N, E, D), got {v!r}")


@dataclass(frozen=True, slots=True)
class Flocam:
    """A UAV's broadcast state (table 3.1). SI units; quantised on the wire.

    On encoding, velocity and acceleration saturate at ±327.67 (m/s, m/s²) and the
    GPS accuracy at 655.35 m; a non-finite accuracy (no fix) is sent as 655.35 m.
    """

    sender_id: int
    message_id: int
    timestamp_s: float
    """Sender's wall clock, Unix seconds."""
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    velocity_ned: Vec3 = (0.0, 0.0, 0.0)
    """m/s, NED."""
    accel_ned: Vec3 = (0.0, 0.0, 0.0)
    """m/s², NED."""
    goal_lat_deg: float | None = None
    """Current goal; None (with goal_lon_deg) when the UAV has none."""
    goal_lon_deg: float | None = None
    flock: int = 0
    """Flock group; 0 flies alone."""
    gps_hacc_m: float = 0.0
    """GPS horizontal accuracy (1σ as the receiver reports it), metres."""
    mission_state: int = 0
    """Sender's mission state (runtime MissionState value)."""
    alarm_cause: int = 0
    """Why it is in ALARM (``AlarmCause`` value, 0..15; 0 otherwise)."""

    def __post_init__(self) -> None:
        _check_header(self.sender_id, self.message_id, self.timestamp_s)
        _check_latlon("position", self.lat_deg, self.lon_deg)
        alt_cm = self.alt_amsl_m * 100.0
        if not (math.isfinite(alt_cm) and -_I32_MAX <= round(alt_cm) <= _I32_MAX):
            raise ValueError(
                f"alt_amsl_m must be finite and within ±21474 km, got {self.alt_amsl_m}"
            )
        _check_vec("velocity_ned", self.velocity_ned)
        _check_vec("accel_ned", self.accel_ned)
        if (self.goal_lat_deg is None) != (self.goal_lon_deg is None):
            raise ValueError("goal_lat_deg and goal_lon_deg must both be set or both be None")
        if self.goal_lat_deg is not None and self.goal_lon_deg is not None:
            _check_latlon("goal", self.goal_lat_deg, self.goal_lon_deg)
        _check_int("flock", self.flock, _U16_MAX)
        if self.gps_hacc_m < 0:
            raise ValueError(f"gps_hacc_m must not be negative, got {self.gps_hacc_m}")
        _check_int("mission_state", self.mission_state, 0xFF)
        _check_int("alarm_cause", self.alarm_cause, _CAUSE_MAX)

    @property
    def has_goal(self) -> bool:
        return self.goal_lat_deg is not None


@dataclass(frozen=True, slots=True)
class Service:
    """A base-station command."""

    sender_id: int
    message_id: int
    timestamp_s: float
    """Sender's wall clock, Unix seconds."""
    command: Command
    target_id: int = 0
    """UAV the command is for; 0 = all."""
    hop_limit: int = 0
    """How many times agents may relay it (signed); 0: never (the 31-byte frame)."""
    hops: int = 0
    """Relays so far (on the wire after the tag, not signed); 0 from the base station."""

    def __post_init__(self) -> None:
        _check_header(self.sender_id, self.message_id, self.timestamp_s)
        if not isinstance(self.command, Command):
            raise ValueError(f"command must be a Command, got {self.command!r}")
        _check_int("target_id", self.target_id, _U16_MAX)
        _check_int("hop_limit", self.hop_limit, 0xFF)
        _check_int("hops", self.hops, self.hop_limit)

    @property
    def relayable(self) -> bool:
        """Whether an agent that accepts it should re-broadcast it."""
        return self.hops < self.hop_limit


Message = Flocam | Service

#: Sender id the base station uses (UAV ids start at 1).
BASE_STATION_ID = 0


@dataclass(frozen=True, slots=True)
class Rejected:
    """Why a frame was dropped. ``sender_id`` only once the header has been read."""

    reason: RejectReason
    sender_id: int | None = None
    detail: str = ""


class Keyring:
    """Fleet keys by key id (0…255). Several may be valid at once so that keys can be
    rotated: receivers accept all of them, senders use ``send_key_id``.
    """

    __slots__ = ("_hash", "_keys", "_send_key_id")

    def __init__(self, keys: Mapping[int, bytes], send_key_id: int | None = None) -> None:
        if not keys:
            raise ValueError("a keyring needs at least one key")
        checked: dict[int, bytes] = {}
        for key_id, key in keys.items():
            _check_int("key id", key_id, 0xFF)
            if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
                raise ValueError(f"key {key_id} must be {KEY_BYTES} bytes")
            checked[key_id] = bytes(key)
        if send_key_id is None:
            if len(checked) != 1:
                raise ValueError("send_key_id is required when the keyring has several keys")
            send_key_id = next(iter(checked))
        if send_key_id not in checked:
            raise ValueError(f"send key id {send_key_id} is not in the keyring {sorted(checked)}")
        self._keys: Mapping[int, bytes] = MappingProxyType(checked)
        self._send_key_id = send_key_id
        self._hash = hash((tuple(sorted(checked.items())), send_key_id))

    @property
    def keys(self) -> Mapping[int, bytes]:
        """Read-only view of all keys."""
        return self._keys

    @property
    def send_key_id(self) -> int:
        return self._send_key_id

    @property
    def send_key(self) -> bytes:
        return self._keys[self._send_key_id]

    def key(self, key_id: int) -> bytes | None:
        return self._keys.get(key_id)

    def with_key(self, key_id: int, key: bytes, *, send: bool = True) -> Keyring:
        """A new keyring with ``key_id`` added (or replaced), by default as the send key."""
        keys = dict(self._keys)
        keys[key_id] = key
        return Keyring(keys, key_id if send else self._send_key_id)

    def without_key(self, key_id: int) -> Keyring:
        """A new keyring with ``key_id`` retired; the send key cannot be retired."""
        if key_id == self._send_key_id:
            raise ValueError(f"key {key_id} is the send key; make another key the send key first")
        if key_id not in self._keys:
            raise ValueError(f"key {key_id} is not in the keyring")
        return Keyring({k: v for k, v in self._keys.items() if k != key_id}, self._send_key_id)

    def __iter__(self) -> Iterator[int]:
        return iter(sorted(self._keys))

    def __len__(self) -> int:
        return len(self._keys)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Keyring):
            return NotImplemented
        return dict(self._keys) == dict(other._keys) and self._send_key_id == other._send_key_id

    def __hash__(self) -> int:
        return self._hash

    def __repr__(self) -> str:
        # Never print key material.
        return f"Keyring(key_ids={sorted(self._keys)}, send_key_id={self._send_key_id})"


# --- encoding -------------------------------------------------------------------


def _ts_units(timestamp_s: float) -> int:
    return round((timestamp_s - EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S)


def _sat16(x: float, scale: float) -> int:
    return max(-_I16_MAX, min(_I16_MAX, round(x * scale)))


def _e7(deg: float) -> int:
    return round(deg * _E7)


@functools.lru_cache(maxsize=64)
def _mac_template(key: bytes) -> hmac.HMAC:
    # The key schedule (inner and outer pads) done once per key; copies are cheap.
    return hmac.new(key, digestmod=hashlib.sha256)


def _tag(key: bytes, data: bytes) -> bytes:
    mac = _mac_template(key).copy()
    mac.update(data)
    return mac.digest()[:TAG_BYTES]


def _payload(msg: Message) -> bytes:
    if isinstance(msg, Flocam):
        has_goal = msg.goal_lat_deg is not None and msg.goal_lon_deg is not None
        glat = _e7(msg.goal_lat_deg) if msg.goal_lat_deg is not None else 0
        glon = _e7(msg.goal_lon_deg) if msg.goal_lon_deg is not None else 0
        hacc = msg.gps_hacc_m
        hacc_cm = min(_U16_MAX, round(hacc * 100.0)) if math.isfinite(hacc) else _U16_MAX
        vn, ve, vd = (_sat16(x, 100.0) for x in msg.velocity_ned)
        an, ae, ad = (_sat16(x, 100.0) for x in msg.accel_ned)
        return _FLOCAM.pack(
            _e7(msg.lat_deg),
            _e7(msg.lon_deg),
            round(msg.alt_amsl_m * 100.0),
            vn,
            ve,
            vd,
            an,
            ae,
            ad,
            glat,
            glon,
            (_FLAG_HAS_GOAL if has_goal else 0) | (msg.alarm_cause << _CAUSE_SHIFT),
            msg.flock,
            hacc_cm,
            msg.mission_state,
        )
    if msg.hop_limit:
        return _SERVICE_RELAY.pack(int(msg.command), msg.target_id, msg.hop_limit)
    return _SERVICE.pack(int(msg.command), msg.target_id)


def encode(msg: Message, keyring: Keyring) -> bytes:
    """One authenticated frame for ``msg``, tagged with the keyring's send key (a
    SERVICE with a hop limit: the 33-byte relayable frame, its hop count last)."""
    mtype = MsgType.FLOCAM if isinstance(msg, Flocam) else MsgType.SERVICE
    header = _HEADER.pack(
        MAGIC,
        VERSION,
        mtype,
        keyring.send_key_id,
        msg.sender_id,
        msg.message_id,
        _ts_units(msg.timestamp_s).to_bytes(6, "little"),
    )
    body = header + _payload(msg)
    frame = body + _tag(keyring.send_key, body)
    if isinstance(msg, Service) and msg.hop_limit:
        frame += bytes((msg.hops,))
    return frame


def relay_copy(frame: bytes, service: Service) -> bytes | None:
    """The copy of an accepted relayable SERVICE ``frame`` to re-broadcast: the same
    bytes, hop count plus one — or None when ``service`` (what the verifier made of
    ``frame``) is not to be relayed (a 31-byte frame, or the hop limit reached)."""
    if not service.relayable or len(frame) != SERVICE_RELAY_FRAME_BYTES:
        return None
    return bytes(frame[:-1]) + bytes((service.hops + 1,))


def next_timestamp(previous_s: float | None, wall_now_s: float) -> float:
    """A sender timestamp strictly newer on the wire than ``previous_s``.

    Receivers drop frames whose timestamp is not newer than the last one from the same
    sender, so a sender whose wall clock steps back (NTP) or sends twice within 10 µs
    must still move forward.
    """
    if previous_s is None:
        return wall_now_s
    floor = EPOCH_UNIX_S + (_ts_units(previous_s) + 1) / TIMESTAMP_UNITS_PER_S
    return max(wall_now_s, floor)


# --- decoding and verification --------------------------------------------------


def _decode_payload(
    mtype: MsgType,
    sender_id: int,
    message_id: int,
    timestamp_s: float,
    payload: bytes,
    hops: int = 0,
) -> Message | str:
    """The message, or a description of the bad value."""
    if mtype is MsgType.SERVICE:
        hop_limit = 0
        if len(payload) == _SERVICE_RELAY.size:
            cmd, target, hop_limit = _SERVICE_RELAY.unpack(payload)
            if hop_limit == 0:
                return "hop limit 0 in a relayable frame"
        else:
            cmd, target = _SERVICE.unpack(payload)
        if cmd not in Command._value2member_map_:
            return f"unknown command {cmd}"
        if hops > hop_limit:
            return f"hop count {hops} above the hop limit {hop_limit}"
        return Service(sender_id, message_id, timestamp_s, Command(cmd), target, hop_limit, hops)
    (lat, lon, alt, vn, ve, vd, an, ae, ad, glat, glon, flags, flock, hacc, state) = _FLOCAM.unpack(
        payload
    )
    if not (-90 * _E7 <= lat <= 90 * _E7 and -180 * _E7 <= lon <= 180 * _E7):
        return f"position out of range ({lat}, {lon}) e-7 deg"
    if flags & ~_FLAGS_KNOWN:
        return f"reserved flag bits set: {flags:#04x}"
    goal_lat: float | None = None
    goal_lon: float | None = None
    if flags & _FLAG_HAS_GOAL:
        if not (-90 * _E7 <= glat <= 90 * _E7 and -180 * _E7 <= glon <= 180 * _E7):
            return f"goal out of range ({glat}, {glon}) e-7 deg"
        goal_lat, goal_lon = glat / _E7, glon / _E7
    elif glat or glon:
        return "goal coordinates without the has-goal flag"
    return Flocam(
        sender_id=sender_id,
        message_id=message_id,
        timestamp_s=timestamp_s,
        lat_deg=lat / _E7,
        lon_deg=lon / _E7,
        alt_amsl_m=alt / 100.0,
        velocity_ned=(vn / 100.0, ve / 100.0, vd / 100.0),
        accel_ned=(an / 100.0, ae / 100.0, ad / 100.0),
        goal_lat_deg=goal_lat,
        goal_lon_deg=goal_lon,
        flock=flock,
        gps_hacc_m=hacc / 100.0,
        mission_state=state,
        alarm_cause=(flags >> _CAUSE_SHIFT) & _CAUSE_MAX,
    )


class FrameVerifier:
    """Receiver side: parses, authenticates and replay-checks frames.

    Stateful but pure: it remembers the newest accepted timestamp per (sender, type)
    and counts rejections; time comes in as ``now_wall_s`` (Unix seconds). Frames
    with a timestamp older than ``now_wall_s − stale_s`` are "stale", newer than
    ``now_wall_s + future_s`` "future". ``accept`` never raises on any bytes.
    Replace ``keyring`` to rotate keys at run time.
    """

    def __init__(self, keyring: Keyring, *, stale_s: float = 60.0, future_s: float = 60.0) -> None:
        if not (stale_s > 0 and future_s >= 0):
            raise ValueError(f"stale_s must be > 0 and future_s >= 0, got {stale_s}, {future_s}")
        self.keyring = keyring
        self.stale_s = stale_s
        self.future_s = future_s
        self.counts: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        """Rejections by reason (every reason present, starting at 0)."""
        self.accepted = 0
        self._last_ts: dict[tuple[int, int], int] = {}

    def _reject(
        self, reason: RejectReason, sender: int | None = None, detail: str = ""
    ) -> Rejected:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        return Rejected(reason, sender, detail)

    def accept(
        self, frame: bytes | bytearray | memoryview, now_wall_s: float
    ) -> Flocam | Service | Rejected:
        """The authenticated message in ``frame``, or why it was rejected."""
        if not math.isfinite(now_wall_s):
            raise ValueError(f"now_wall_s must be finite, got {now_wall_s}")
        data = bytes(frame)
        if (
            len(data) not in _FRAME_LENGTHS
            or data[0] != MAGIC
            or data[1] != VERSION
            or self.keyring.key(data[3]) is None
        ):
            # Junk (a flood, noise): rejected by the cheap header checks, before any
            # cryptography and without churning the memo of genuine frames.
            opened = _open_frame_uncached(self.keyring, data)
        else:
            opened = _open_frame(self.keyring, data)
        if isinstance(opened, Rejected):
            self.counts[opened.reason] = self.counts.get(opened.reason, 0) + 1
            return opened
        decoded, mtype, ts_units = opened
        sender, timestamp_s = decoded.sender_id, decoded.timestamp_s
        if timestamp_s < now_wall_s - self.stale_s:
            return self._reject("stale", sender, f"{now_wall_s - timestamp_s:.3f} s old")
        if timestamp_s > now_wall_s + self.future_s:
            return self._reject("future", sender, f"{timestamp_s - now_wall_s:.3f} s ahead")
        last = self._last_ts.get((sender, mtype))
        if last is not None and ts_units <= last:
            return self._reject("replay", sender, "timestamp not newer than the last accepted")
        self._last_ts[(sender, mtype)] = ts_units
        self.accepted += 1
        return decoded


def _open_frame_uncached(keyring: Keyring, frame: bytes) -> tuple[Message, MsgType, int] | Rejected:
    """Parse and authenticate ``frame``: ``(message, type, wire timestamp)`` or why not.

    A pure function of its arguments, so it is memoised: in the simulator every
    receiver of a broadcast opens the very same bytes. The stateful checks (age,
    replay) stay in ``FrameVerifier.accept``.
    """
    n = len(frame)
    if n < HEADER_BYTES:
        return Rejected("truncated", None, f"{n} bytes, header needs {HEADER_BYTES}")
    magic, version, type_byte, key_id, sender, message_id, ts_raw = _HEADER.unpack_from(frame)
    if magic != MAGIC:
        return Rejected("bad_magic", None, f"magic {magic:#04x}")
    if version != VERSION:
        return Rejected("bad_version", sender, f"version {version}")
    if type_byte not in MsgType._value2member_map_:
        return Rejected("bad_type", sender, f"type {type_byte}")
    mtype = MsgType(type_byte)
    expected = FRAME_BYTES[mtype]
    hops = 0
    if n < expected:
        return Rejected("truncated", sender, f"{n} bytes, {mtype.name} needs {expected}")
    if mtype is MsgType.SERVICE and n == SERVICE_RELAY_FRAME_BYTES:
        expected = n - 1  # the hop count after the tag is not authenticated
        hops = frame[-1]
    elif n > expected:
        return Rejected("bad_length", sender, f"{n} bytes, {mtype.name} has {expected}")
    key = keyring.key(key_id)
    if key is None:
        return Rejected("unknown_key", sender, f"key id {key_id}")
    body = frame[: expected - TAG_BYTES]
    if not hmac.compare_digest(_tag(key, body), frame[expected - TAG_BYTES : expected]):
        return Rejected("bad_tag", sender)
    ts_units = int.from_bytes(ts_raw, "little")
    timestamp_s = EPOCH_UNIX_S + ts_units / TIMESTAMP_UNITS_PER_S
    try:
        decoded = _decode_payload(mtype, sender, message_id, timestamp_s, body[HEADER_BYTES:], hops)
    except ValueError as exc:  # a value the dataclass refuses, e.g. altitude −2^31 cm
        decoded = str(exc)
    if isinstance(decoded, str):
        return Rejected("bad_value", sender, decoded)
    return decoded, mtype, ts_units


_open_frame = functools.lru_cache(maxsize=1024)(_open_frame_uncached)


# --- key files ------------------------------------------------------------------

KEYFILE_HEADER: Final = "swarm-agent-keys v1"


def keyfile_bytes(keyring: Keyring) -> bytes:
    """The key-file text for ``keyring``.

    Format: a header line, ``send ID``, then one ``ID HEX`` line per key (64 hex
    digits); ``#`` comments and blank lines are allowed.
    """
    lines = [
        KEYFILE_HEADER,
        "# Fleet keys of swarm-agent. Secret: keep this file mode 0600.",
        f"send {keyring.send_key_id}",
        *(f"{kid} {keyring.keys[kid].hex()}" for kid in keyring),
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def parse_keyfile(text: str) -> Keyring:
    """Parse key-file text; ValueError names the line that is wrong."""
    keys: dict[int, bytes] = {}
    send: int | None = None
    seen_header = False
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if not seen_header:
            if line != KEYFILE_HEADER:
                raise ValueError(f"line {lineno}: not a key file (expected {KEYFILE_HEADER!r})")
            seen_header = True
            continue
        parts = line.split()
        if len(parts) != 2:
            raise ValueError(f"line {lineno}: expected 'send ID' or 'ID HEX'")
        word, value = parts
        if word == "send":
            if send is not None:
                raise ValueError(f"line {lineno}: second 'send' line")
            send = _parse_key_id(value, lineno)
            continue
        kid = _parse_key_id(word, lineno)
        if kid in keys:
            raise ValueError(f"line {lineno}: key id {kid} appears twice")
        try:
            key = bytes.fromhex(value)
        except ValueError:
            raise ValueError(f"line {lineno}: key {kid} is not hexadecimal") from None
        if len(key) != KEY_BYTES:
            raise ValueError(
                f"line {lineno}: key {kid} has {len(key)} bytes, needs {KEY_BYTES} "
                f"({2 * KEY_BYTES} hex digits)"
            )
        keys[kid] = key
    if not seen_header:
        raise ValueError(f"empty key file (expected {KEYFILE_HEADER!r} first)")
    if not keys:
        raise ValueError("the key file holds no keys")
    if send is None and len(keys) > 1:
        raise ValueError("several keys but no 'send ID' line saying which one to send with")
    if send is not None and send not in keys:
        raise ValueError(f"send key id {send} has no key line")
    return Keyring(keys, send)


def _parse_key_id(text: str, lineno: int) -> int:
    if not (text.isascii() and text.isdigit()) or not 0 <= int(text) <= 0xFF:
        raise ValueError(f"line {lineno}: key id must be an integer 0…255, got {text!r}")
    return int(text)
