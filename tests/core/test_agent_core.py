"""The agent core's decisions without an event loop: frames, telemetry and commands in at
given times; setpoints, FLOCAMs, ALARM reasons, endings and log notes out."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import pytest

from swarm_agent.core import messages as msg
from swarm_agent.core.agent_core import (
    LINK_GAP_LOG_S,
    AgentCore,
    Ending,
    Setpoint,
)
from swarm_agent.core.agent_rules import CLOCK_CHECK_MIN_REJECTED
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import AlarmCause, MissionEvent, MissionState
from swarm_agent.core.neighbours import OwnState, Vec2, Vec3
from swarm_agent.core.params import BehaviourParams

S, E = MissionState, MissionEvent
ORIGIN = Origin(47.397742, 8.545594, 488.0)
PARAMS = BehaviourParams(max_speed_mps=5.0, altitude_m=10.0)
KEYRING = msg.Keyring({1: bytes(range(32))})
WALL0 = 1.8e9  # the wall clock at loop time 0


@dataclass(frozen=True)
class Safety:
    geofence_radius_m: float = 200.0
    min_altitude_m: float = 2.0
    max_altitude_m: float = 60.0
    battery_floor_pct: float = 20.0
    telemetry_stale_s: float = 1.0
    link_grace_s: float = 1.0
    lost_link_action: Literal["land", "hold"] = "land"
    goal_blocked_s: float = 20.0
    goal_blocked_action: Literal["hold", "land"] = "hold"


@dataclass(frozen=True)
class Settings:
    uav_id: int = 1
    origin: Origin = ORIGIN
    goals_ne: tuple[Vec2, ...] = ((30.0, 0.0),)
    params: BehaviourParams = PARAMS
    flock: int = 0
    land_at_end: bool = True
    safety: Safety = field(default_factory=Safety)
    setpoint_hz: float = 20.0


@dataclass(frozen=True)
class Telem:
    time_s: float = 0.0
    position_ned: Vec3 = (0.0, 0.0, -10.0)
    velocity_ned: Vec3 = (0.0, 0.0, 0.0)
    accel_ned: Vec3 = (0.0, 0.0, 0.0)
    gps_hacc_m: float = 1.0
    battery_pct: float = 90.0
    link_ok: bool = True
    link_silent_s: float = 0.0
    latitude_deg: float = ORIGIN.lat_deg
    longitude_deg: float = ORIGIN.lon_deg
    altitude_amsl_m: float = ORIGIN.alt_amsl_m + 10.0
    in_air: bool = True
    flight_mode: str = "OFFBOARD"
    mode_report_s: float | None = None


def core_in(state: MissionState, settings: Settings | None = None) -> AgentCore[Telem]:
    """A core taken to ``state`` through the events the adapter raises."""
    c: AgentCore[Telem] = AgentCore(settings or Settings(), KEYRING)
    path = {
        S.IDLE: [],
        S.PREPARING: [E.PREPARE],
        S.AT_START: [E.PREPARE, E.READY],
        S.FLYING: [E.PREPARE, E.READY, E.START],
        S.LANDING: [E.PREPARE, E.READY, E.LAND],
    }[state]
    for ev in path:
        c.handle(ev, 0.0)
    assert c.mission.state is state
    c.notes_to_log()
    c.state_changed()
    return c


def command(cmd: msg.Command, target: int, wall: float, mid: int = 1) -> bytes:
    service = msg.Service(
        sender_id=msg.BASE_STATION_ID,
        message_id=mid,
        timestamp_s=wall,
        command=cmd,
        target_id=target,
    )
    return msg.encode(service, KEYRING)


def peer_flocam(sender: int, wall: float, north_m: float = 20.0, mid: int = 1) -> bytes:
    lat, lon, alt = ORIGIN.to_geodetic(north_m, 0.0, -10.0)
    m = msg.Flocam(
        sender_id=sender,
        message_id=mid,
        timestamp_s=wall,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        gps_hacc_m=1.0,
        mission_state=int(S.FLYING),
    )
    return msg.encode(m, KEYRING)


def test_a_start_command_for_this_uav_starts_the_mission_and_is_noted() -> None:
    c = core_in(S.AT_START)
    m = c.on_frame(command(msg.Command.START, 1, WALL0 + 5.0), 5.0, WALL0 + 5.0)
    assert isinstance(m, msg.Service)
    assert c.mission.state is S.AT_START  # on_frame only verifies; the command is separate
    assert c.on_command(m, 5.0) is E.START
    assert c.mission.state is S.FLYING and c.counters["service"] == 1
    notes = c.notes_to_log()
    assert [n.event for n in notes] == ["command", "state"]
    assert notes[0].state == "AT_START" and notes[1].fields["new"] == "FLYING"
    assert c.state_changed() and not c.state_changed()


def test_a_command_for_another_uav_changes_nothing() -> None:
    c = core_in(S.AT_START)
    m = c.on_frame(command(msg.Command.START, 2, WALL0), 0.0, WALL0)
    assert isinstance(m, msg.Service)
    assert c.on_command(m, 0.0) is None
    assert c.mission.state is S.AT_START and not c.state_changed()
    assert "service" not in c.counters and c.notes_to_log() == []


def test_a_neighbours_flocam_enters_the_table_and_our_own_id_does_not() -> None:
    c = core_in(S.FLYING)
    assert isinstance(c.on_frame(peer_flocam(2, WALL0), 0.0, WALL0), msg.Flocam)
    assert [n.id for n in c.table] == [2] and c.counters["flocam"] == 1
    c.on_frame(peer_flocam(1, WALL0 + 0.1), 0.1, WALL0 + 0.1)
    assert [n.id for n in c.table] == [2] and c.counters["own_id"] == 1


def test_a_silent_neighbour_expires_after_the_hold_and_is_noted() -> None:
    c = core_in(S.FLYING)
    c.on_frame(peer_flocam(2, WALL0), 0.0, WALL0)
    assert c.expire(1.0) == []
    gone = c.expire(100.0)
    assert gone == [2] and list(c.table) == []
    assert [n.event for n in c.notes_to_log()] == ["neighbours_expired"]


def test_stale_frames_of_a_peer_and_none_accepted_raise_the_clock_alarm() -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(Telem(), 0.0)
    assert c.check(0.0) is None
    for k in range(CLOCK_CHECK_MIN_REJECTED):
        now = 0.2 * (k + 1)
        # Our wall clock is two minutes ahead of the sender's.
        m = c.on_frame(peer_flocam(2, WALL0 + now, mid=k + 1), now, WALL0 + now + 120.0)
        assert isinstance(m, msg.Rejected) and m.reason == "stale"
        c.on_telemetry(Telem(time_s=now), now)
        assert c.check(now) is None  # the clock is looked at once a second
    assert c.peer_clock_rejected == CLOCK_CHECK_MIN_REJECTED
    reason = c.check(1.0)
    assert reason is not None and reason.startswith("clock:")


def test_stale_commands_of_the_base_station_do_not_count_against_the_clock() -> None:
    c = core_in(S.FLYING)
    for k in range(5):
        c.on_frame(command(msg.Command.STOP, 9, WALL0, mid=k + 1), 0.0, WALL0 + 120.0)
    assert c.peer_clock_rejected == 0


def test_planning_towards_the_goal_streams_a_setpoint_ahead_feed_forward_near_it() -> None:
    c = core_in(S.FLYING)
    assert c.plan(0.0) is None  # no telemetry yet: nothing to stream
    c.on_telemetry(Telem(), 0.0)
    sp = c.plan(0.0)
    assert sp is not None and sp is c.setpoint
    north, east, down = sp.position_ned
    assert 0.0 < north <= 30.0 and east == pytest.approx(0.0, abs=1e-9) and down == -10.0
    assert 0.0 < sp.speed_mps <= PARAMS.max_speed_mps
    assert sp.ff_ne == (0.0, 0.0)  # a full flight step: the position loop alone flies it
    assert c.decision is not None and not c.decision.arrived
    # Two metres short of the goal, the feed-forward carries the UAV into it.
    c.on_telemetry(Telem(time_s=0.5, position_ned=(28.0, 0.0, -10.0)), 0.5)
    sp = c.plan(0.5)
    assert sp is not None and sp.position_ned == (30.0, 0.0, -10.0)
    assert sp.ff_ne[0] > 0.0 and sp.ff_ne[1] == pytest.approx(0.0, abs=1e-9)


def test_no_planning_unless_flying() -> None:
    c = core_in(S.AT_START)
    c.on_telemetry(Telem(), 0.0)
    assert c.plan(0.0) is None and c.decision is None


def test_at_the_goal_the_mission_ends_and_the_uav_hovers_without_feed_forward() -> None:
    c = core_in(S.FLYING)
    c.setpoint = Setpoint((29.0, 0.0, -10.0), 2.0, (1.0, 0.0))
    c.on_telemetry(Telem(position_ned=(30.0, 0.0, -10.0)), 3.0)
    sp = c.plan(3.0)
    assert c.mission.state is S.AT_GOAL and c.state_changed()
    assert sp == Setpoint((29.0, 0.0, -10.0), 2.0, (0.0, 0.0))


def test_a_goal_blocked_by_a_hovering_neighbour_holds_here_and_is_noted() -> None:
    settings = Settings(safety=Safety(goal_blocked_s=1.0))
    c = core_in(S.FLYING, settings)
    here = (24.0, 0.0, -10.0)
    blocked_at = None
    for k in range(60):
        now = 0.1 * k
        wall = WALL0 + now
        c.on_frame(peer_flocam(2, wall, north_m=30.0, mid=k + 1), now, wall)
        c.on_telemetry(Telem(time_s=now, position_ned=here), now)
        c.plan(now)
        if c.goal_blocked_s is not None:
            blocked_at = now
            break
    assert blocked_at is not None and c.goal_blocked_s == blocked_at
    assert c.counters["goal_blocked"] == 1
    assert "goal_blocked" in [n.event for n in c.notes_to_log()]
    c.on_telemetry(Telem(time_s=blocked_at + 0.1, position_ned=here), blocked_at + 0.1)
    sp = c.plan(blocked_at + 0.1)
    assert sp is not None and sp.position_ned[:2] == here[:2]  # holds where it was
    assert c.mission.state is S.FLYING


@pytest.mark.parametrize(
    ("telem", "radio", "expected"),
    [
        (Telem(), True, None),
        (Telem(), False, "radio unhealthy"),
        (Telem(battery_pct=10.0), True, "battery"),
        (Telem(position_ned=(250.0, 0.0, -10.0)), True, "geofence"),
        (Telem(link_ok=False), True, "vehicle link lost"),
        (Telem(time_s=-5.0), True, "telemetry stale"),
    ],
)
def test_the_supervisor_check(telem: Telem, radio: bool, expected: str | None) -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(telem, 0.0)
    reason = c.check(0.0, radio)
    if expected is None:
        assert reason is None
    else:
        assert reason is not None and reason.startswith(expected)
    assert c.mission.state is S.FLYING  # the adapter raises the ALARM


def test_nothing_is_checked_in_alarm_or_once_done() -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(Telem(battery_pct=1.0), 0.0)
    c.alarm("task planner died", 0.0)
    assert c.check(0.0, False) is None


def test_the_mode_watch_counts_only_once_offboard_was_accepted() -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(Telem(time_s=10.0, flight_mode="POSCTL"), 10.0)
    assert c.check(10.0) is None  # not offboard yet: the mode is not watched
    c.offboard_started(10.0)
    c.on_telemetry(Telem(time_s=10.5, flight_mode="OFFBOARD"), 10.5)
    assert c.check(10.5) is None
    c.on_telemetry(Telem(time_s=11.0, flight_mode="POSCTL"), 11.0)
    reason = c.check(11.0)
    assert reason is not None and reason.startswith("flight mode changed")
    c.offboard_stopped()
    assert c.check(11.0) is None


def test_a_link_gap_ridden_out_is_counted_and_noted_when_it_ends() -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(Telem(time_s=0.0, link_silent_s=LINK_GAP_LOG_S + 0.2), 0.0)
    assert c.check(0.0) is None and "link_gaps" not in c.counters
    c.on_telemetry(Telem(time_s=0.1), 0.1)
    assert c.check(0.1) is None
    assert c.counters["link_gaps"] == 1
    (note,) = c.notes_to_log()
    assert note.event == "vehicle_link_gap" and note.fields["gap_s"] == pytest.approx(0.5)


def test_flocam_says_what_the_telemetry_says_and_ids_and_timestamps_move_on() -> None:
    c = core_in(S.FLYING)
    assert c.flocam(0.0, WALL0) is None and not c.broadcasting
    c.on_telemetry(Telem(velocity_ned=(2.0, 0.0, 0.0)), 0.0)
    assert c.broadcasting
    a = c.flocam(0.0, WALL0)
    b = c.flocam(0.0, WALL0)  # the same instant: still strictly newer on the wire
    assert a is not None and b is not None
    assert a.message_id == (int(WALL0 * 10) & 0xFFFFFFFF) + 1  # from the wall clock
    assert b.message_id == a.message_id + 1
    assert b.timestamp_s > a.timestamp_s
    assert a.velocity_ned == (2.0, 0.0, 0.0) and a.mission_state == int(S.FLYING)
    glat, glon, _ = ORIGIN.to_geodetic(30.0, 0.0, -10.0)
    assert (a.goal_lat_deg, a.goal_lon_deg) == (glat, glon) and a.alarm_cause == 0
    # Decodes as sent.
    frame = msg.encode(a, KEYRING)
    assert isinstance(msg.FrameVerifier(KEYRING).accept(frame, WALL0), msg.Flocam)


def test_flocam_in_alarm_with_stale_telemetry_reports_position_only_and_the_cause() -> None:
    c = core_in(S.FLYING)
    c.on_telemetry(Telem(velocity_ned=(2.0, 0.0, 0.0)), 0.0)
    c.alarm("vehicle link lost", 5.0)
    m = c.flocam(5.0, WALL0 + 5.0)
    assert m is not None and m.velocity_ned == (0.0, 0.0, 0.0)
    assert m.gps_hacc_m > 1.0 + c.drift_bound_m
    assert m.alarm_cause == int(AlarmCause.LINK) and m.mission_state == int(S.ALARM)
    assert c.farewell(5.0, WALL0 + 5.0) is None  # not DONE


def test_the_farewell_says_done() -> None:
    c = core_in(S.LANDING)
    c.on_telemetry(Telem(in_air=False), 0.0)
    c.handle(E.LANDED, 1.0)
    assert not c.broadcasting
    m = c.farewell(1.0, WALL0 + 1.0)
    assert m is not None and m.mission_state == int(S.DONE)


def test_hover_here_holds_the_position_at_the_mission_altitude() -> None:
    c = core_in(S.FLYING)
    with pytest.raises(ValueError):
        c.hover_here()
    c.on_telemetry(Telem(position_ned=(3.0, -4.0, -7.5)), 0.0)
    assert c.hover_here() == Setpoint((3.0, -4.0, -10.0), PARAMS.max_speed_mps, (0.0, 0.0))


@pytest.mark.parametrize(
    ("state", "in_air", "reason", "settings", "ending"),
    [
        (S.FLYING, True, "battery 10% below floor", Settings(), Ending.ALARM_LAND),
        (S.FLYING, False, "battery 10% below floor", Settings(), Ending.ALARM_GROUND),
        (S.FLYING, True, "vehicle link lost", Settings(), Ending.ALARM_LAND),
        (
            S.FLYING,
            True,
            "vehicle link lost",
            Settings(safety=Safety(lost_link_action="hold")),
            Ending.ALARM_HOLD,
        ),
        (S.FLYING, True, None, Settings(), Ending.LAND),
        (S.FLYING, False, None, Settings(), Ending.LAND),  # LAND is raised first
        (S.AT_START, True, None, Settings(), Ending.LAND),
        (S.LANDING, False, None, Settings(), Ending.LAND),
        (S.IDLE, False, None, Settings(), Ending.NOTHING),
    ],
)
def test_the_ending(
    state: MissionState, in_air: bool, reason: str | None, settings: Settings, ending: Ending
) -> None:
    c = core_in(state, settings)
    c.on_telemetry(Telem(in_air=in_air), 0.0)
    if reason is not None:
        c.alarm(reason, 0.0)
    assert c.ending() is ending


@pytest.mark.parametrize(
    ("land_at_end", "in_air", "ending"),
    [
        (True, True, Ending.LAND),
        (True, False, Ending.GROUND),
        (False, True, Ending.HOLD),
    ],
)
def test_the_ending_at_the_goal(land_at_end: bool, in_air: bool, ending: Ending) -> None:
    c = core_in(S.FLYING, Settings(land_at_end=land_at_end))
    c.on_telemetry(Telem(position_ned=(30.0, 0.0, -10.0), in_air=in_air), 0.0)
    c.plan(0.0)
    assert c.mission.state is S.AT_GOAL and c.ending() is ending


def test_the_alarm_beacon_lasts_while_the_uav_may_be_airborne() -> None:
    c = core_in(S.FLYING)
    assert not c.beacon_needed(0.0)  # nothing known: nothing to tell
    c.on_telemetry(Telem(), 0.0)
    c.alarm("vehicle link lost", 0.0)
    assert c.beacon_needed(0.5)
    c.on_telemetry(Telem(time_s=1.0, in_air=False, link_ok=False), 1.0)
    assert c.beacon_needed(1.0)  # on the ground, but the link says nothing fresh
    c.on_telemetry(Telem(time_s=2.0, in_air=False), 2.0)
    assert not c.beacon_needed(2.0)
    assert c.beacon_needed(2.0 + 5.0)  # that news went stale: it may have taken off again


def _goal_flocam(sender: int, wall: float, north_m: float, east_m: float, goal: Vec2) -> bytes:
    lat, lon, alt = ORIGIN.to_geodetic(north_m, east_m, -10.0)
    glat, glon, _ = ORIGIN.to_geodetic(goal[0], goal[1], -10.0)
    m = msg.Flocam(
        sender_id=sender,
        message_id=1,
        timestamp_s=wall,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        goal_lat_deg=glat,
        goal_lon_deg=glon,
        gps_hacc_m=1.0,
        mission_state=int(S.FLYING),
    )
    return msg.encode(m, KEYRING)


def test_landing_on_pads_plans_to_its_pad_announces_the_shared_goal_and_keeps_it() -> None:
    from swarm_agent.core.landing import pads

    goal = (30.0, 0.0)
    params = PARAMS.replace(landing="pads")
    c = core_in(S.FLYING, Settings(uav_id=3, params=params, goals_ne=(goal,)))
    for sender in (1, 2):  # far off to the east, both announcing the same goal
        c.on_frame(_goal_flocam(sender, WALL0, 0.0, 80.0 + 20.0 * sender, goal), 0.0, WALL0)
    c.on_telemetry(Telem(), 0.0)
    c.plan(0.0)
    pad = pads(goal, params)[2]  # rank 2 of ids 1, 2, 3 (about UAV 1's goal as decoded: ±1 cm)
    assert c.decision is not None
    assert c.decision.goal_distance_m == pytest.approx(math.dist((0.0, 0.0), pad), abs=0.05)
    (note,) = [n for n in c.notes_to_log() if n.event == "landing_pad"]
    assert note.fields["members"] == [1, 2, 3] and note.fields["pad_index"] == 2
    f = c.flocam(0.0, WALL0)
    glat, glon, _ = ORIGIN.to_geodetic(goal[0], goal[1], -10.0)
    assert f is not None and (f.goal_lat_deg, f.goal_lon_deg) == (glat, glon)
    # Both fall silent and expire: the pad stays (their pads stay theirs).
    c.expire(1000.0)
    assert not c.table.estimates(OwnState(3, (0.0, 0.0), (0.0, 0.0)), 1000.0, 1.0)
    c.on_telemetry(Telem(time_s=1000.0), 1000.0)
    c.plan(1000.0)
    assert c.decision is not None
    assert c.decision.goal_distance_m == pytest.approx(math.dist((0.0, 0.0), pad), abs=0.05)
    assert not [n for n in c.notes_to_log() if n.event == "landing_pad"]


def test_a_flock_member_leaves_its_flock_for_its_pad_for_good() -> None:
    goal = (0.0, 0.0)
    params = PARAMS.replace(landing="pads")
    c = core_in(S.FLYING, Settings(uav_id=2, params=params, goals_ne=(goal,), flock=1))
    c.on_telemetry(Telem(position_ned=(-30.0, 0.0, -10.0)), 0.0)
    c.plan(0.0)
    assert c.decision is not None and c.decision.flocking  # far out: with the flock
    near = params.max_flock_distance_m - 1.0
    c.on_telemetry(Telem(time_s=1.0, position_ned=(-near, 0.0, -10.0)), 1.0)
    c.plan(1.0)
    assert not c.decision.flocking
    assert [n.event for n in c.notes_to_log()].count("landing_leaves_flock") == 1
    # Pulled back out beyond that distance, it still flies alone to its pad.
    c.on_telemetry(Telem(time_s=2.0, position_ned=(-30.0, 0.0, -10.0)), 2.0)
    c.plan(2.0)
    assert not c.decision.flocking
