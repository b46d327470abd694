"""The pure swarm view: positions from the origin, closest pair, pairs under their
limit, message loss from message ids, alerts. Time is passed in by hand."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Flocam
from swarm_agent.core.mission import MissionState
from swarm_agent.watch.view import SwarmView

ORIGIN = Origin(50.685, 10.938, 510.0)
T0 = 1_800_000_000.0


def flocam(
    uav: int,
    north: float,
    east: float,
    *,
    mid: int = 1,
    t: float = T0,
    flock: int = 0,
    state: MissionState = MissionState.FLYING,
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
    hacc: float = 1.0,
    goal: tuple[float, float] | None = (30.0, 0.0),
) -> Flocam:
    lat, lon, alt = ORIGIN.to_geodetic(north, east, -10.0)
    glat = glon = None
    if goal is not None:
        glat, glon, _ = ORIGIN.to_geodetic(goal[0], goal[1], 0.0)
    return Flocam(
        sender_id=uav,
        message_id=mid,
        timestamp_s=t,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        velocity_ned=vel,
        goal_lat_deg=glat,
        goal_lon_deg=glon,
        flock=flock,
        gps_hacc_m=hacc,
        mission_state=int(state),
    )


def test_rows_are_metres_from_the_origin_with_speed_heading_and_goal() -> None:
    v = SwarmView(ORIGIN)
    h = v.hear(flocam(3, 12.0, -4.0, vel=(0.0, 2.0, 0.0)), T0 + 0.05)
    assert h.ned == pytest.approx((12.0, -4.0, -10.0), abs=0.02)
    (row,) = v.snapshot(T0 + 1.05).rows
    assert (row.id, row.state) == (3, "FLYING")
    assert (row.north_m, row.east_m, row.down_m) == pytest.approx((12.0, -4.0, -10.0), abs=0.02)
    assert row.speed_mps == pytest.approx(2.0)
    assert row.heading_deg == pytest.approx(90.0)  # flying east
    assert row.goal_ne == pytest.approx((30.0, 0.0), abs=0.02)
    assert row.age_s == pytest.approx(1.0)
    assert row.closest_id is None and row.alerts == ()


def test_closest_pair_and_pairs_under_their_limit() -> None:
    v = SwarmView(ORIGIN, safety_distance_m=5.0, min_flock_distance_m=2.0)
    v.hear(flocam(1, 0.0, 0.0), T0)
    v.hear(flocam(2, 4.0, 0.0), T0)  # 4 m from uav 1: under the 5 m safety distance
    v.hear(flocam(3, 30.0, 0.0, flock=7), T0)
    v.hear(flocam(4, 33.0, 0.0, flock=7), T0)  # same flock, 3 m: above its 2 m limit
    s = v.snapshot(T0)
    assert s.closest is not None
    assert (s.closest.a, s.closest.b) == (3, 4) and s.closest.distance_m == pytest.approx(3.0, 0.01)
    assert s.closest.limit_m == 2.0 and not s.closest.violating
    assert [(p.a, p.b) for p in s.too_close] == [(1, 2)]
    rows = {r.id: r for r in s.rows}
    assert rows[1].closest_id == 2 and rows[1].closest_m == pytest.approx(4.0, abs=0.01)
    assert "too close" in rows[1].alerts and "too close" in rows[2].alerts
    assert "too close" not in rows[3].alerts


def test_loss_is_estimated_from_gaps_in_the_message_ids() -> None:
    v = SwarmView(ORIGIN)
    heard = [i for i in range(1, 41) if i % 4 != 0]  # every fourth message lost
    for k, mid in enumerate(heard):
        v.hear(flocam(1, 0.0, 0.0, mid=mid, t=T0 + k), T0 + k)
    loss = v.loss(1)
    assert loss is not None and loss == pytest.approx(1 - 30 / 39, abs=1e-9)  # ids 1..39
    (row,) = v.snapshot(T0 + len(heard)).rows
    assert any(a.startswith("loss ") for a in row.alerts)


def test_loss_needs_a_few_messages_and_restarts_with_the_agent() -> None:
    v = SwarmView(ORIGIN)
    for mid in (100, 101, 102):
        v.hear(flocam(1, 0.0, 0.0, mid=mid), T0)
    assert v.loss(1) is None
    for mid in range(103, 110):
        v.hear(flocam(1, 0.0, 0.0, mid=mid), T0)
    assert v.loss(1) == 0.0
    for mid in (5, 6, 8, 9, 10):  # the agent restarted: ids start again
        v.hear(flocam(1, 0.0, 0.0, mid=mid), T0)
    assert v.loss(1) == pytest.approx(1 - 5 / 6)


def test_alerts_for_alarm_silence_and_gps() -> None:
    v = SwarmView(ORIGIN, comm_period_s=1.0)
    v.hear(flocam(1, 0.0, 0.0, state=MissionState.ALARM), T0)
    v.hear(flocam(2, 50.0, 0.0, hacc=4.5), T0 + 9.0)
    rows = {r.id: r for r in v.snapshot(T0 + 10.0).rows}
    assert rows[1].alerts[0] == "ALARM" and "silent 10 s" in rows[1].alerts
    assert rows[2].alerts == ("GPS ±4.5 m",)


def test_without_an_origin_the_first_uav_heard_sets_it() -> None:
    v = SwarmView(None)
    assert v.snapshot(T0).origin is None
    v.hear(flocam(5, 10.0, 20.0), T0)
    h = v.hear(flocam(6, 10.0, 25.0), T0)
    assert v.origin_source == "first UAV heard (uav 5)"
    assert h.ned[0] == pytest.approx(0.0, abs=0.02) and h.ned[1] == pytest.approx(5.0, abs=0.02)


def test_snapshot_json_is_plain_and_finite() -> None:
    v = SwarmView(ORIGIN)
    v.hear(flocam(1, 0.0, 0.0), T0)
    v.hear(flocam(1, 1.0, 0.0, mid=2, t=T0 + 1), T0 + 1)
    d = v.snapshot(T0 + 1, trails=True).to_json()
    assert d["rows"][0]["closest_m"] is None
    assert d["trails"]["1"] == [[0.0, 0.0], [1.0, 0.0]]

    def walk(x: object) -> None:
        if isinstance(x, float):
            assert math.isfinite(x)
        elif isinstance(x, dict):
            for y in x.values():
                walk(y)
        elif isinstance(x, list):
            for y in x:
                walk(y)

    walk(d)


def test_bad_limits_are_refused() -> None:
    with pytest.raises(ValueError, match="must be > 0"):
        SwarmView(ORIGIN, safety_distance_m=0.0)
