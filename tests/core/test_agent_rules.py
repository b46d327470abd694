"""The agent's decisions without an event loop: commands, stale-telemetry FLOCAMs, the
supervisor's checks, the clock check and the ALARM landing policy."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import pytest

from swarm_agent.core import messages as msg
from swarm_agent.core.agent_rules import (
    ALARM_DRIFT_MPS,
    CLOCK_CHECK_MIN_REJECTED,
    CLOCK_CHECK_WINDOW_S,
    ClockCheck,
    alarm_action,
    command_event,
    reported_kinematics,
    vehicle_check,
)
from swarm_agent.core.mission import MissionEvent, MissionState
from swarm_agent.core.neighbours import Vec3

S = MissionState


@dataclass(frozen=True)
class Telem:
    time_s: float = 10.0
    position_ned: Vec3 = (3.0, 4.0, -10.0)
    velocity_ned: Vec3 = (1.0, 2.0, 0.0)
    accel_ned: Vec3 = (0.1, 0.0, 0.0)
    gps_hacc_m: float = 1.0
    battery_pct: float = 80.0
    link_ok: bool = True
    link_silent_s: float = 0.0


@dataclass(frozen=True)
class Limits:
    geofence_radius_m: float = 100.0
    min_altitude_m: float = 2.0
    max_altitude_m: float = 60.0
    battery_floor_pct: float = 20.0
    telemetry_stale_s: float = 1.0
    link_grace_s: float = 1.0
    lost_link_action: Literal["land", "hold"] = "land"


def service(command: msg.Command, target: int) -> msg.Service:
    return msg.Service(
        sender_id=0, message_id=1, timestamp_s=1.8e9, command=command, target_id=target
    )


def test_commands_for_me_or_all_raise_their_event() -> None:
    assert command_event(service(msg.Command.START, 0), 3) is MissionEvent.START
    assert command_event(service(msg.Command.LAND, 3), 3) is MissionEvent.LAND
    assert command_event(service(msg.Command.STOP, 0), 3) is MissionEvent.STOP
    assert command_event(service(msg.Command.LAND, 4), 3) is None


def test_fresh_telemetry_is_reported_as_it_is() -> None:
    k = reported_kinematics(Telem(), now=10.5, stale_s=1.0, drift_bound_m=4.0)
    assert (k.velocity_ned, k.accel_ned, k.gps_hacc_m) == ((1.0, 2.0, 0.0), (0.1, 0.0, 0.0), 1.0)


@pytest.mark.parametrize(("t", "now"), [(Telem(), 12.0), (Telem(link_ok=False), 10.0)])
def test_stale_or_lost_telemetry_reports_position_only_and_widens(t: Telem, now: float) -> None:
    k = reported_kinematics(t, now=now, stale_s=1.0, drift_bound_m=4.0)
    assert k.velocity_ned == (0.0, 0.0, 0.0) and k.accel_ned == (0.0, 0.0, 0.0)
    assert k.gps_hacc_m == pytest.approx(1.0 + 4.0 + ALARM_DRIFT_MPS * (now - t.time_s))
    # The drift term stops at twice the accuracy.
    late = reported_kinematics(t, now=now + 1000.0, stale_s=1.0, drift_bound_m=4.0)
    assert late.gps_hacc_m == pytest.approx(1.0 + 4.0 + 2.0)


def test_supervisor_checks_in_order() -> None:
    lim = Limits()
    ok = Telem()
    assert vehicle_check(S.FLYING, ok, 10.5, lim) is None
    assert vehicle_check(S.FLYING, replace(ok, link_ok=False), 10.5, lim) == "vehicle link lost"
    silent = vehicle_check(S.FLYING, replace(ok, link_silent_s=1.5), 10.5, lim)
    assert silent is not None and "no position for 1.50 s" in silent
    assert vehicle_check(S.FLYING, ok, 11.5, lim) == "telemetry stale (1.50 s)"
    low = replace(ok, battery_pct=10.0)
    assert vehicle_check(S.AT_START, low, 10.5, lim) == "battery 10% below floor 20%"
    assert vehicle_check(S.LANDING, low, 10.5, lim) is None  # landing anyway
    far = replace(ok, position_ned=(80.0, 80.0, -10.0))
    fence = vehicle_check(S.FLYING, far, 10.5, lim)
    assert fence is not None and fence.startswith("geofence: 113.1 m")
    assert vehicle_check(S.AT_START, far, 10.5, lim) is None  # the fence counts while FLYING
    low_alt = replace(ok, position_ned=(0.0, 0.0, -1.0))
    assert vehicle_check(S.FLYING, low_alt, 10.5, lim) == "geofence: altitude 1.0 m outside band"


def test_mode_check_is_asked_last_and_only_in_flying() -> None:
    asked: list[int] = []

    def mode() -> str:
        asked.append(1)
        return "flight mode HOLD"

    assert vehicle_check(S.FLYING, Telem(), 10.5, Limits(), mode) == "flight mode HOLD"
    assert vehicle_check(S.FLYING, Telem(link_ok=False), 10.5, Limits(), mode) == (
        "vehicle link lost"
    )
    assert vehicle_check(S.AT_START, Telem(), 10.5, Limits(), mode) is None
    assert len(asked) == 1


def test_clock_check_needs_rejections_and_no_acceptance_within_the_window() -> None:
    c = ClockCheck()
    assert c.check(0.0, 0, 5) is None
    assert c.check(1.0, CLOCK_CHECK_MIN_REJECTED - 1, 5) is None
    reason = c.check(2.0, CLOCK_CHECK_MIN_REJECTED, 5)
    assert reason is not None and reason.startswith(f"clock: {CLOCK_CHECK_MIN_REJECTED} ")
    # One FLOCAM accepted in the window: the clocks are fine.
    c = ClockCheck()
    c.check(0.0, 0, 5)
    assert c.check(1.0, 10, 6) is None
    # Old rejections fall out of the window.
    c = ClockCheck()
    c.check(0.0, 0, 5)
    c.check(1.0, 10, 5)
    assert c.check(1.0 + CLOCK_CHECK_WINDOW_S + 0.1, 10, 5) is None


def test_alarm_landing_policy() -> None:
    assert alarm_action("battery 10% below floor 20%", Limits(lost_link_action="hold")) == "land"
    assert alarm_action("vehicle link lost", Limits(lost_link_action="hold")) == "hold"
    assert alarm_action("vehicle link lost", Limits()) == "land"
    assert alarm_action(None, Limits(lost_link_action="hold")) == "land"
