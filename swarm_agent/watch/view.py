"""The swarm as a listener hears it: one row per UAV from its FLOCAM messages — local
position, speed, closest neighbour, age of the last message, message loss estimated
from message ids, GPS accuracy, alerts — and the closest pair of the whole swarm.
Pure: the caller passes every message with ``now`` (its wall clock, Unix seconds).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import AlarmCause, MissionState

#: Message ids kept per UAV for the loss estimate.
LOSS_WINDOW = 60
#: A UAV unheard for this many comm periods is flagged "silent".
SILENT_PERIODS = 3.0
#: Loss above this share is flagged.
LOSS_ALERT = 0.2
#: GPS accuracy above this is flagged, metres.
GPS_ALERT_M = 3.0
_ID_MOD = 1 << 32


def cause_name(value: int) -> str:
    """The ALARM cause's name in lower case ("" for none, its number when unknown)."""
    if value == 0:
        return ""
    try:
        return AlarmCause(value).name.lower()
    except ValueError:
        return str(value)


def state_name(value: int) -> str:
    """The mission state's name (its number when unknown)."""
    try:
        return MissionState(value).name
    except ValueError:
        return str(value)


@dataclass(frozen=True, slots=True)
class Heard:
    """One accepted FLOCAM, converted to the listener's frame (what the log records)."""

    uav: int
    received_s: float
    """Listener's wall clock when it arrived, Unix s."""
    sent_s: float
    message_id: int
    ned: tuple[float, float, float]
    vel: tuple[float, float, float]
    goal_ne: tuple[float, float] | None
    flock: int
    gps_hacc_m: float
    state: str
    alarm: str = ""
    """The ALARM cause it broadcasts (``AlarmCause`` name, lower case), or ""."""

    def record(self) -> dict[str, Any]:
        """The JSON-lines record (``event: "flocam"``)."""
        return {
            "event": "flocam",
            "ts": round(self.received_s, 4),
            "uav": self.uav,
            "msg_id": self.message_id,
            "sent_ts": round(self.sent_s, 4),
            "ned": [round(x, 3) for x in self.ned],
            "vel": [round(x, 3) for x in self.vel],
            "goal": None if self.goal_ne is None else [round(x, 3) for x in self.goal_ne],
            "flock": self.flock,
            "hacc": round(self.gps_hacc_m, 2),
            "state": self.state,
            **({"alarm": self.alarm} if self.alarm else {}),
        }


@dataclass(frozen=True, slots=True)
class UavRow:
    """One UAV as the view shows it."""

    id: int
    flock: int
    state: str
    north_m: float
    east_m: float
    down_m: float
    speed_mps: float
    heading_deg: float | None
    """Course over ground, degrees clockwise from north; None when hovering."""
    goal_ne: tuple[float, float] | None
    closest_id: int | None
    closest_m: float | None
    age_s: float
    loss: float | None
    """Share of messages lost, from the gaps in the last message ids (None: too few)."""
    gps_hacc_m: float
    messages: int
    alerts: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Pair:
    """Two UAVs and their distance, with the limit that applies to them."""

    a: int
    b: int
    distance_m: float
    limit_m: float

    @property
    def violating(self) -> bool:
        return self.distance_m < self.limit_m


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything the view shows at one instant."""

    time_s: float
    origin: tuple[float, float, float] | None
    origin_source: str
    rows: tuple[UavRow, ...]
    closest: Pair | None
    too_close: tuple[Pair, ...]
    accepted: int
    rejected: dict[str, int]
    safety_distance_m: float
    min_flock_distance_m: float
    commands: tuple[tuple[float, str, int], ...] = ()
    trails: dict[int, list[tuple[float, float]]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """A plain-JSON document (the web page's message)."""
        d = asdict(self)
        d["trails"] = {str(k): v for k, v in self.trails.items()}
        return _finite(d)


def _finite(x: Any) -> Any:
    if isinstance(x, float):
        return round(x, 3) if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


@dataclass
class _Track:
    last: Heard
    ids: deque[int] = field(default_factory=lambda: deque(maxlen=LOSS_WINDOW))
    messages: int = 0
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=120))


class SwarmView:
    """The listener's table of UAVs. Without an ``origin`` the first UAV heard sets it."""

    def __init__(
        self,
        origin: Origin | None = None,
        *,
        safety_distance_m: float = 5.0,
        min_flock_distance_m: float = 2.0,
        comm_period_s: float = 1.0,
        origin_source: str = "given",
    ) -> None:
        if not (safety_distance_m > 0 and min_flock_distance_m > 0 and comm_period_s > 0):
            raise ValueError(
                "safety_distance_m, min_flock_distance_m and comm_period_s must be > 0"
            )
        self.origin = origin
        self.origin_source = origin_source if origin is not None else "none yet"
        self.safety_distance_m = safety_distance_m
        self.min_flock_distance_m = min_flock_distance_m
        self.comm_period_s = comm_period_s
        self.tracks: dict[int, _Track] = {}
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.commands: deque[tuple[float, str, int]] = deque(maxlen=5)
        """The last service commands heard (time, command, target), sent by others."""

    def reject(self, reason: str) -> None:
        """Count a frame the verifier dropped."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def hear(self, m: msg.Flocam, now_s: float) -> Heard:
        """Take one accepted FLOCAM that arrived at ``now_s``."""
        if self.origin is None:
            self.origin = Origin(m.lat_deg, m.lon_deg, m.alt_amsl_m)
            self.origin_source = f"first UAV heard (uav {m.sender_id})"
        o = self.origin
        ned = o.to_ned(m.lat_deg, m.lon_deg, m.alt_amsl_m)
        goal: tuple[float, float] | None = None
        if m.goal_lat_deg is not None and m.goal_lon_deg is not None:
            g = o.to_ned(m.goal_lat_deg, m.goal_lon_deg, o.alt_amsl_m)
            goal = (g[0], g[1])
        h = Heard(
            uav=m.sender_id,
            received_s=now_s,
            sent_s=m.timestamp_s,
            message_id=m.message_id,
            ned=ned,
            vel=m.velocity_ned,
            goal_ne=goal,
            flock=m.flock,
            gps_hacc_m=m.gps_hacc_m,
            state=state_name(m.mission_state),
            alarm=cause_name(m.alarm_cause),
        )
        tr = self.tracks.get(h.uav)
        if tr is None:
            tr = self.tracks[h.uav] = _Track(h)
        elif (h.message_id - tr.last.message_id) % _ID_MOD > _ID_MOD // 2:
            tr.ids.clear()  # ids went backwards: the agent restarted
        tr.last = h
        tr.ids.append(h.message_id)
        tr.messages += 1
        tr.trail.append((round(ned[0], 2), round(ned[1], 2)))
        self.accepted += 1
        return h

    def loss(self, uav: int) -> float | None:
        """Share of ``uav``'s messages lost over its last message ids (None: < 5 heard)."""
        tr = self.tracks.get(uav)
        if tr is None or len(tr.ids) < 5:
            return None
        first = tr.ids[0]
        span = max((i - first) % _ID_MOD for i in tr.ids) + 1
        return max(0.0, 1.0 - len(set(tr.ids)) / span)

    def _limit(self, a: Heard, b: Heard) -> float:
        same = a.flock != 0 and a.flock == b.flock
        return self.min_flock_distance_m if same else self.safety_distance_m

    def snapshot(self, now_s: float, *, trails: bool = False) -> Snapshot:
        """The table at ``now_s``: the last position heard of every UAV."""
        ids = sorted(self.tracks)
        last = {u: self.tracks[u].last for u in ids}
        pairs: list[Pair] = []
        nearest: dict[int, tuple[float, int]] = {}
        for k, a in enumerate(ids):
            for b in ids[k + 1 :]:
                d = math.dist(last[a].ned, last[b].ned)
                pairs.append(Pair(a, b, d, self._limit(last[a], last[b])))
                if d < nearest.get(a, (math.inf, 0))[0]:
                    nearest[a] = (d, b)
                if d < nearest.get(b, (math.inf, 0))[0]:
                    nearest[b] = (d, a)
        closest = min(pairs, key=lambda p: p.distance_m) if pairs else None
        too_close = tuple(sorted((p for p in pairs if p.violating), key=lambda p: p.distance_m))
        close_ids = {u for p in too_close for u in (p.a, p.b)}
        rows = []
        for u in ids:
            h = last[u]
            age = max(0.0, now_s - h.received_s)
            loss = self.loss(u)
            speed = math.hypot(h.vel[0], h.vel[1])
            heading = math.degrees(math.atan2(h.vel[1], h.vel[0])) % 360.0 if speed > 0.2 else None
            alerts: list[str] = []
            if h.state == "ALARM":
                alerts.append(f"ALARM: {h.alarm}" if h.alarm else "ALARM")
            if age > SILENT_PERIODS * self.comm_period_s:
                alerts.append(f"silent {age:.0f} s")
            if loss is not None and loss > LOSS_ALERT:
                alerts.append(f"loss {100 * loss:.0f} %")
            if h.gps_hacc_m > GPS_ALERT_M:
                alerts.append(f"GPS ±{h.gps_hacc_m:.1f} m")
            if u in close_ids:
                alerts.append("too close")
            near = nearest.get(u)
            rows.append(
                UavRow(
                    id=u,
                    flock=h.flock,
                    state=h.state,
                    north_m=h.ned[0],
                    east_m=h.ned[1],
                    down_m=h.ned[2],
                    speed_mps=speed,
                    heading_deg=heading,
                    goal_ne=h.goal_ne,
                    closest_id=near[1] if near else None,
                    closest_m=near[0] if near else None,
                    age_s=age,
                    loss=loss,
                    gps_hacc_m=h.gps_hacc_m,
                    messages=self.tracks[u].messages,
                    alerts=tuple(alerts),
                )
            )
        o = self.origin
        return Snapshot(
            time_s=now_s,
            origin=None if o is None else (o.lat_deg, o.lon_deg, o.alt_amsl_m),
            origin_source=self.origin_source,
            rows=tuple(rows),
            closest=closest,
            too_close=too_close,
            accepted=self.accepted,
            rejected=dict(self.rejected),
            safety_distance_m=self.safety_distance_m,
            min_flock_distance_m=self.min_flock_distance_m,
            commands=tuple(self.commands),
            trails={u: list(self.tracks[u].trail) for u in ids} if trails else {},
        )
