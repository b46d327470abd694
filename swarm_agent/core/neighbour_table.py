"""The neighbour table (SPEC §2, table 3.1): the latest state of every neighbour
heard from, duplicate/replay suppression by message id, expiry, and the estimates
the planner uses. Pure (``now`` is passed in). Imports ``core`` only.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator

from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Flocam
from swarm_agent.core.mission import MissionState
from swarm_agent.core.neighbours import (
    NeighbourEstimate,
    NeighbourState,
    OwnState,
    Vec3,
    estimate,
)

#: Mission states in which a neighbour that falls silent is kept (it may be in the air):
#: ``expire``'s ``hold_s`` applies to them, ``ttl_s`` to the others.
HOLD_STATES = frozenset(
    int(s)
    for s in (MissionState.AT_START, MissionState.FLYING, MissionState.AT_GOAL, MissionState.ALARM)
)
#: The nearest a widened estimate is put (keeps the offset's direction defined), m.
MIN_WIDENED_DISTANCE_M = 0.1

_SERIAL_BITS = 32
_HALF = 1 << (_SERIAL_BITS - 1)
_MOD = 1 << _SERIAL_BITS


def message_id_newer(new: int, old: int) -> bool:
    """RFC 1982 serial-number comparison of 32-bit message ids: is ``new`` after ``old``?

    Ids wrap from 2^32 − 1 to 0. An id exactly half the space away is undefined in
    RFC 1982; we call it not newer (dropped), the safe side.
    """
    diff = (new - old) % _MOD
    return 0 < diff < _HALF


class NeighbourTable:
    """The latest accepted state per neighbour id, with counters.

    ``counts`` keys: ``accepted`` (updates taken), ``new`` (neighbours first heard or
    heard again after expiry), ``duplicate`` (message id not newer), ``own`` (a
    state carrying ``own_id``), ``expired``.
    """

    def __init__(self, own_id: int | None = None) -> None:
        self.own_id = own_id
        self._rows: dict[int, NeighbourState] = {}
        self._heard_s: dict[int, float] = {}
        self.counts: dict[str, int] = dict.fromkeys(
            ("accepted", "new", "duplicate", "own", "expired"), 0
        )

    @property
    def duplicates(self) -> int:
        return self.counts["duplicate"]

    def update(self, state: NeighbourState, now: float) -> bool:
        """Take ``state`` unless its message id is not newer than the last one seen."""
        if self.own_id is not None and state.id == self.own_id:
            self.counts["own"] += 1
            return False
        last = self._rows.get(state.id)
        if last is not None and not message_id_newer(state.message_id, last.message_id):
            self.counts["duplicate"] += 1
            return False
        if last is None:
            self.counts["new"] += 1
        self._rows[state.id] = state
        self._heard_s[state.id] = now
        self.counts["accepted"] += 1
        return True

    def expire(self, now: float, ttl_s: float, *, hold_s: float | None = None) -> list[int]:
        """Remove neighbours not heard from for longer than ``ttl_s``; their ids, sorted.

        ``hold_s`` (≥ ``ttl_s``): how long a neighbour whose last message said it was in
        the air (``HOLD_STATES``) is kept instead — a transmitter that fell silent does not
        make its UAV vanish; ``estimates`` widens it meanwhile."""
        hold = ttl_s if hold_s is None else max(ttl_s, hold_s)
        rows = self._rows
        gone = sorted(
            i
            for i, t in self._heard_s.items()
            if now - t > (hold if rows[i].mission_state in HOLD_STATES else ttl_s)
        )
        for i in gone:
            del self._rows[i]
            del self._heard_s[i]
        self.counts["expired"] += len(gone)
        return gone

    def get(self, neighbour_id: int) -> NeighbourState | None:
        return self._rows.get(neighbour_id)

    def heard_s(self, neighbour_id: int) -> float | None:
        """When the last accepted update from ``neighbour_id`` arrived (``now`` of update)."""
        return self._heard_s.get(neighbour_id)

    def __len__(self) -> int:
        return len(self._rows)

    def __contains__(self, neighbour_id: object) -> bool:
        return neighbour_id in self._rows

    def __iter__(self) -> Iterator[NeighbourState]:
        """The rows, by neighbour id."""
        return iter([self._rows[i] for i in sorted(self._rows)])

    def estimates(
        self,
        own: OwnState,
        now: float,
        comm_period_s: float,
        *,
        nominal_hacc_m: float | None = None,
        silent_growth_mps: float = 0.0,
    ) -> list[NeighbourEstimate]:
        """Every neighbour (except ``own.id``) dead-reckoned to its next message, by id.

        Each is then *widened* by its uncertainty beyond what the reaction distance
        already budgets for (``uncertainty_m``): the planner sees it at the near edge of
        that disc, i.e. as if the safety distance were larger by it."""
        out = []
        for n in self:
            if n.id == own.id:
                continue
            e = estimate(own, n, now, comm_period_s)
            u = uncertainty_m(n, now, comm_period_s, nominal_hacc_m, silent_growth_mps)
            out.append(widened(e, u) if u > 0.0 else e)
        return out


def uncertainty_m(
    n: NeighbourState,
    now: float,
    comm_period_s: float,
    nominal_hacc_m: float | None,
    silent_growth_mps: float,
) -> float:
    """How much farther from its estimate a neighbour may be than the reaction distance
    allows for: the GPS accuracy it reports above ``nominal_hacc_m`` (a UAV in ALARM
    reports how far it may have drifted), plus ``silent_growth_mps`` for every second it
    has been silent beyond one comm period (a message or more missed)."""
    u = 0.0
    if nominal_hacc_m is not None and math.isfinite(n.gps_hacc_m):
        u += max(0.0, n.gps_hacc_m - nominal_hacc_m)
    silent = now - n.received_s - comm_period_s
    if silent > 0.0:
        u += silent_growth_mps * silent
    return u


def widened(e: NeighbourEstimate, u: float) -> NeighbourEstimate:
    """``e`` moved ``u`` metres nearer along the line to me (not nearer than
    ``MIN_WIDENED_DISTANCE_M``): the near edge of its uncertainty disc."""
    d = e.distance_m
    if d <= 0.0:
        return e
    nd = max(d - u, min(d, MIN_WIDENED_DISTANCE_M))
    k = nd / d
    return dataclasses.replace(e, offset_ne=(e.offset_ne[0] * k, e.offset_ne[1] * k), distance_m=nd)


def neighbour_state_from_flocam(
    msg: Flocam, origin: Origin, received_s: float, own_wall_now: float | None = None
) -> NeighbourState:
    """A table row from an accepted FLOCAM, converted to the receiver's NED frame.

    ``position_time_s`` is ``received_s``: the sender's timestamp comes from another
    operator's clock, which is not synchronised with ours, so ``received_s − (wall −
    timestamp)`` could put the fix seconds in the past or the future. Taking the
    receive time ignores only the radio latency (tens of ms on an XBee), an error of
    latency × speed, far below GPS accuracy. ``own_wall_now`` is accepted for callers
    that have it but not used for that reason.

    Velocity and acceleration are used as sent: NED axes of two origins a few km apart
    differ by well under a milliradian.
    """
    return _state_from_flocam(msg, origin, received_s)


@functools.lru_cache(maxsize=256)
def _state_from_flocam(msg: Flocam, origin: Origin, received_s: float) -> NeighbourState:
    # Memoised (a pure function of frozen values): in the simulator every receiver of a
    # broadcast converts the very same message at the very same instant.
    north, east, down = _to_ned(origin, msg.lat_deg, msg.lon_deg, msg.alt_amsl_m)
    goal: tuple[float, float] | None = None
    if msg.goal_lat_deg is not None and msg.goal_lon_deg is not None:
        gn, ge, _ = _to_ned(origin, msg.goal_lat_deg, msg.goal_lon_deg, msg.alt_amsl_m)
        goal = (gn, ge)
    vn, ve, _vd = msg.velocity_ned
    an, ae, _ad = msg.accel_ned
    return NeighbourState(
        id=msg.sender_id,
        message_id=msg.message_id,
        received_s=received_s,
        sender_timestamp_s=msg.timestamp_s,
        position_time_s=received_s,
        position_ne=(north, east),
        down_m=down,
        velocity_ne=(vn, ve),
        accel_ne=(an, ae),
        goal_ne=goal,
        flock=msg.flock,
        gps_hacc_m=msg.gps_hacc_m,
        mission_state=msg.mission_state,
    )


@functools.lru_cache(maxsize=1024)
def _to_ned(origin: Origin, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Vec3:
    # Memoised: in the simulator every receiver of a frame converts the same point.
    return origin.to_ned(lat_deg, lon_deg, alt_amsl_m)
