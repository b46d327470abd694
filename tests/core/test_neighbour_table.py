"""Neighbour table: duplicates with 32-bit wrap-around, expiry, estimates (SPEC §2)."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Flocam
from swarm_agent.core.neighbour_table import (
    NeighbourTable,
    message_id_newer,
    neighbour_state_from_flocam,
)
from swarm_agent.core.neighbours import NeighbourState, OwnState

ORIGIN = Origin(47.3977419, 8.5455938, 488.0)
WALL = 1_750_000_000.0


def row(id: int = 2, message_id: int = 10, t: float = 0.0, **kw: object) -> NeighbourState:
    base: dict[str, object] = dict(
        id=id,
        message_id=message_id,
        received_s=t,
        sender_timestamp_s=WALL + t,
        position_time_s=t,
        position_ne=(10.0, 0.0),
        down_m=-10.0,
        velocity_ne=(0.0, 0.0),
        accel_ne=(0.0, 0.0),
        goal_ne=None,
        flock=0,
        gps_hacc_m=1.0,
    )
    base.update(kw)
    return NeighbourState(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("new", "old", "newer"),
    [
        (11, 10, True),
        (10, 10, False),
        (9, 10, False),
        (0, 0xFFFFFFFF, True),  # wrapped
        (5, 0xFFFFFFF0, True),
        (0xFFFFFFF0, 5, False),
        (10 + 2**31 - 1, 10, True),
        (10 + 2**31, 10, False),  # undefined in RFC 1982: treated as not newer
    ],
)
def test_serial_number_comparison(new: int, old: int, newer: bool) -> None:
    assert message_id_newer(new % 2**32, old) is newer


def test_update_drops_duplicates_and_replays() -> None:
    t = NeighbourTable()
    assert t.update(row(message_id=10), 0.0)
    assert not t.update(row(message_id=10, position_ne=(99.0, 0.0)), 0.1)
    assert not t.update(row(message_id=9), 0.2)
    assert t.get(2) is not None and t.get(2).position_ne == (10.0, 0.0)  # type: ignore[union-attr]
    assert t.update(row(message_id=11, t=1.0), 1.0)
    assert t.counts == {"accepted": 2, "new": 1, "duplicate": 2, "own": 0, "expired": 0}
    assert t.duplicates == 2


def test_update_across_wrap_around() -> None:
    t = NeighbourTable()
    assert t.update(row(message_id=0xFFFFFFFF), 0.0)
    assert t.update(row(message_id=0), 1.0)
    assert not t.update(row(message_id=0xFFFFFFFE), 1.1)


def test_own_id_is_ignored() -> None:
    t = NeighbourTable(own_id=2)
    assert not t.update(row(id=2), 0.0)
    assert len(t) == 0 and t.counts["own"] == 1


def test_expire_after_ttl() -> None:
    t = NeighbourTable()
    t.update(row(id=2, t=0.0), 0.0)
    t.update(row(id=3, t=2.0), 2.0)
    assert t.expire(3.0, ttl_s=3.0) == []  # exactly ttl: still there
    assert t.expire(3.5, ttl_s=3.0) == [2]
    assert t.get(2) is None and 3 in t and len(t) == 1
    # A duplicate does not keep a neighbour alive.
    assert not t.update(row(id=3, message_id=10, t=4.0), 4.0)
    assert t.expire(5.01, ttl_s=3.0) == [3]
    assert t.counts["expired"] == 2
    # Heard again after expiry: a fresh row, whatever its message id.
    assert t.update(row(id=3, message_id=1, t=6.0), 6.0)
    assert t.counts["new"] == 3


def test_iteration_is_by_id() -> None:
    t = NeighbourTable()
    for i in (5, 2, 9):
        t.update(row(id=i), 0.0)
    assert [n.id for n in t] == [2, 5, 9]


def test_estimates_dead_reckon_to_the_next_message() -> None:
    t = NeighbourTable()
    # Neighbour 10 m north flying south at 1 m/s, heard at t=0; me at origin, still.
    t.update(row(id=2, position_ne=(10.0, 0.0), velocity_ne=(-1.0, 0.0)), 0.0)
    t.update(row(id=1, position_ne=(50.0, 0.0)), 0.0)  # carries my own id: skipped
    own = OwnState(id=1, position_ne=(0.0, 0.0), velocity_ne=(0.0, 0.0))
    (e,) = t.estimates(own, now=0.5, comm_period_s=1.0)
    assert e.id == 2
    assert e.position_ne == pytest.approx((9.5, 0.0))
    assert e.estimated_position_ne == pytest.approx((9.0, 0.0))  # at t_next = 1.0
    assert e.offset_ne == pytest.approx((-9.0, 0.0)) and e.distance_m == pytest.approx(9.0)


def flocam(**kw: object) -> Flocam:
    lat, lon, alt = ORIGIN.to_geodetic(30.0, -40.0, -12.0)
    glat, glon, _ = ORIGIN.to_geodetic(100.0, 0.0, -12.0)
    base: dict[str, object] = dict(
        sender_id=4,
        message_id=77,
        timestamp_s=WALL,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        velocity_ned=(1.0, 2.0, 0.5),
        accel_ned=(0.1, -0.2, 0.0),
        goal_lat_deg=glat,
        goal_lon_deg=glon,
        flock=2,
        gps_hacc_m=0.8,
        mission_state=3,
    )
    base.update(kw)
    return Flocam(**base)  # type: ignore[arg-type]


def test_state_from_flocam_converts_to_own_ned() -> None:
    s = neighbour_state_from_flocam(flocam(), ORIGIN, received_s=12.5, own_wall_now=WALL + 0.2)
    assert (s.id, s.message_id, s.flock, s.mission_state) == (4, 77, 2, 3)
    assert s.position_ne == pytest.approx((30.0, -40.0), abs=1e-6)
    assert s.down_m == pytest.approx(-12.0, abs=1e-6)
    assert s.goal_ne == pytest.approx((100.0, 0.0), abs=1e-6)
    assert s.velocity_ne == (1.0, 2.0) and s.accel_ne == (0.1, -0.2)
    assert s.received_s == 12.5 and s.position_time_s == 12.5
    assert s.sender_timestamp_s == WALL and s.gps_hacc_m == 0.8


def test_state_from_flocam_in_another_origin() -> None:
    """A UAV of another operator with its own origin sees the same position."""
    other = Origin(47.40, 8.55, 400.0)
    s = neighbour_state_from_flocam(flocam(goal_lat_deg=None, goal_lon_deg=None), other, 0.0, WALL)
    n, e, d = other.to_ned(*ORIGIN.to_geodetic(30.0, -40.0, -12.0))
    assert s.position_ne == pytest.approx((n, e), abs=1e-6) and s.down_m == pytest.approx(d)
    assert s.goal_ne is None
    assert math.hypot(*s.position_ne) > 100.0  # really in the other frame


def test_a_silent_neighbour_in_the_air_is_held_and_widened_until_expiry() -> None:
    from swarm_agent.core.mission import MissionState

    t = NeighbourTable()
    flying = int(MissionState.FLYING)
    t.update(row(id=2, position_ne=(20.0, 0.0), mission_state=flying), 0.0)
    t.update(row(id=3, position_ne=(-20.0, 0.0), mission_state=int(MissionState.LANDING)), 0.0)
    own = OwnState(id=1, position_ne=(0.0, 0.0), velocity_ne=(0.0, 0.0))
    kw = {"nominal_hacc_m": 1.0, "silent_growth_mps": 1.0}
    # Heard within one comm period: as it is.
    e2, e3 = t.estimates(own, 0.8, 1.0, **kw)
    assert e2.distance_m == pytest.approx(20.0) and e3.distance_m == pytest.approx(20.0)
    # Silent for 2.5 s beyond one period: 2.5 m nearer, along the same line.
    e2, _ = t.estimates(own, 3.5, 1.0, **kw)
    assert e2.distance_m == pytest.approx(17.5)
    assert e2.offset_ne == pytest.approx((-17.5, 0.0))
    # The landing one expires at the ttl; the flying one is held until hold_s.
    assert t.expire(3.5, 3.0, hold_s=10.0) == [3]
    assert t.expire(9.9, 3.0, hold_s=10.0) == []
    (e2,) = t.estimates(own, 9.9, 1.0, **kw)
    assert e2.distance_m == pytest.approx(20.0 - 8.9)
    # Never nearer than MIN_WIDENED_DISTANCE_M, direction kept.
    (e2,) = t.estimates(own, 9.9, 1.0, nominal_hacc_m=1.0, silent_growth_mps=10.0)
    assert e2.distance_m == pytest.approx(0.1) and e2.offset_ne[0] < 0
    assert t.expire(10.01, 3.0, hold_s=10.0) == [2]
    # Without hold_s: the ttl for everyone, as before.
    t.update(row(id=4, mission_state=flying), 0.0)
    assert t.expire(3.01, 3.0) == [4]


def test_reported_accuracy_beyond_the_nominal_widens_a_neighbour() -> None:
    t = NeighbourTable()
    t.update(row(id=2, position_ne=(12.0, 0.0), gps_hacc_m=4.5), 0.0)
    own = OwnState(id=1, position_ne=(0.0, 0.0), velocity_ne=(0.0, 0.0))
    (e,) = t.estimates(own, 0.5, 1.0, nominal_hacc_m=1.0)
    assert e.distance_m == pytest.approx(12.0 - 3.5)
    (e,) = t.estimates(own, 0.5, 1.0)  # no nominal: the reported accuracy is not used
    assert e.distance_m == pytest.approx(12.0)
    t.update(row(id=2, message_id=11, position_ne=(12.0, 0.0), gps_hacc_m=math.inf), 0.6)
    (e,) = t.estimates(own, 0.7, 1.0, nominal_hacc_m=1.0)  # no fix reported: not widened
    assert e.distance_m == pytest.approx(12.0)
