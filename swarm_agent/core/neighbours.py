"""Neighbour information (SPEC §2, table 3.1): the per-neighbour value type and the
estimate at the next message. Positions are in the receiver's local NED frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class OwnState:
    """What the planner needs to know about this UAV at ``now``."""

    id: int
    position_ne: Vec2
    """Own horizontal position, metres north/east of the mission origin."""
    velocity_ne: Vec2
    """Own horizontal velocity, m/s."""
    flock: int = 0
    """Flock group; 0 flies alone."""
    gps_hacc_m: float | None = None
    """Own GPS horizontal accuracy (1σ) now; None: the behaviour key ``gps_hacc_m``."""
    down_m: float | None = None
    """Own height as NED down (negative up); None: unknown (gaps are then horizontal)."""


@dataclass(frozen=True, slots=True)
class NeighbourState:
    """One row of the neighbour table (table 3.1), as last received.

    ``position_time_s`` is the time (receiver's monotonic clock) at which
    ``position_ne`` was valid; dead reckoning starts there.
    """

    id: int
    message_id: int
    """Message id of the last accepted FLOCAM from this sender."""
    received_s: float
    """Receiver's monotonic time of that message."""
    sender_timestamp_s: float
    """Sender's wall-clock timestamp carried in the message."""
    position_time_s: float
    """Receiver-clock time at which position_ne was valid."""
    position_ne: Vec2
    down_m: float
    velocity_ne: Vec2
    accel_ne: Vec2
    goal_ne: Vec2 | None
    flock: int
    gps_hacc_m: float
    mission_state: int = 0


@dataclass(frozen=True, slots=True)
class NeighbourEstimate:
    """A neighbour as the planner sees it: dead-reckoned to its next message (SPEC §2)."""

    id: int
    flock: int
    position_ne: Vec2
    """Neighbour's current (last known, dead-reckoned to now) position."""
    velocity_ne: Vec2
    estimated_position_ne: Vec2
    """p_j^e: its position when its next message is due."""
    offset_ne: Vec2
    """d_j^e = p^e − p_j^e: from the neighbour to me, at the next message."""
    distance_m: float
    """‖d_j^e‖."""
    goal_ne: Vec2 | None = None
    gps_hacc_m: float | None = None
    """The GPS accuracy (1σ) the neighbour reported; None when unknown."""
    age_s: float = 0.0
    """How old the neighbour's position is: ``now − position_time_s`` (≥ 0)."""
    down_m: float | None = None
    """The neighbour's NED down, as reported; None: unknown."""
    mission_state: int = 0
    """Its mission state as broadcast (``MissionState`` value; 0: unknown or IDLE)."""


def estimate(
    own: OwnState, n: NeighbourState, now: float, comm_period_s: float
) -> NeighbourEstimate:
    """Dead-reckon both parties to the time the neighbour's next message is due."""
    t_next = n.received_s + comm_period_s
    if t_next <= now:
        t_next = now + comm_period_s
    dt_j = t_next - n.position_time_s
    dt_me = t_next - now
    pje = (n.position_ne[0] + n.velocity_ne[0] * dt_j, n.position_ne[1] + n.velocity_ne[1] * dt_j)
    pe = (
        own.position_ne[0] + own.velocity_ne[0] * dt_me,
        own.position_ne[1] + own.velocity_ne[1] * dt_me,
    )
    d = (pe[0] - pje[0], pe[1] - pje[1])
    dt_now = now - n.position_time_s
    pnow = (
        n.position_ne[0] + n.velocity_ne[0] * dt_now,
        n.position_ne[1] + n.velocity_ne[1] * dt_now,
    )
    return NeighbourEstimate(
        id=n.id,
        flock=n.flock,
        position_ne=pnow,
        velocity_ne=n.velocity_ne,
        estimated_position_ne=pje,
        offset_ne=d,
        distance_m=math.hypot(d[0], d[1]),
        goal_ne=n.goal_ne,
        gps_hacc_m=n.gps_hacc_m,
        age_s=dt_now if dt_now > 0.0 else 0.0,
        down_m=n.down_m,
        mission_state=n.mission_state,
    )
