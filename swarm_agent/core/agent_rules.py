"""The agent's decisions that need no event loop: what a service command means, what an
outgoing FLOCAM says when telemetry is stale, the supervisor's checks, the clock check and
the ALARM landing policy; ``runtime/agent.py`` applies them."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionEvent, MissionState
from swarm_agent.core.neighbours import Vec3

#: The supervisor's clock check: this many stale/future rejections within the window,
#: with no FLOCAM accepted, mean this UAV cannot be heard (or hear) — ALARM.
CLOCK_CHECK_WINDOW_S = 5.0
CLOCK_CHECK_MIN_REJECTED = 3
#: How fast the reported position accuracy of a UAV in ALARM that lost its flight
#: controller grows while it may still be hovering (GPS drift under a holding autopilot).
ALARM_DRIFT_MPS = 0.1

#: What a base-station command asks of the mission.
COMMAND_EVENTS: dict[msg.Command, MissionEvent] = {
    msg.Command.START: MissionEvent.START,
    msg.Command.STOP: MissionEvent.STOP,
    msg.Command.LAND: MissionEvent.LAND,
}


class TelemetryView(Protocol):
    """The parts of a telemetry snapshot (``vehicles.base.Telemetry``) the rules read."""

    @property
    def time_s(self) -> float: ...

    @property
    def position_ned(self) -> Vec3: ...

    @property
    def velocity_ned(self) -> Vec3: ...

    @property
    def accel_ned(self) -> Vec3: ...

    @property
    def gps_hacc_m(self) -> float: ...

    @property
    def battery_pct(self) -> float: ...

    @property
    def link_ok(self) -> bool: ...

    @property
    def link_silent_s(self) -> float: ...


class LimitsView(Protocol):
    """The safety limits (``runtime.config.SafetyLimits``) the rules read."""

    @property
    def geofence_radius_m(self) -> float: ...

    @property
    def min_altitude_m(self) -> float: ...

    @property
    def max_altitude_m(self) -> float: ...

    @property
    def battery_floor_pct(self) -> float: ...

    @property
    def telemetry_stale_s(self) -> float: ...

    @property
    def link_grace_s(self) -> float: ...

    @property
    def lost_link_action(self) -> Literal["land", "hold"]: ...


def command_event(service: msg.Service, own_id: int) -> MissionEvent | None:
    """The mission event a service command addressed to this UAV (or to all) raises."""
    if service.target_id not in (0, own_id):
        return None
    return COMMAND_EVENTS[service.command]


@dataclass(frozen=True, slots=True)
class Kinematics:
    """What an outgoing FLOCAM reports of the UAV's motion."""

    velocity_ned: Vec3
    accel_ned: Vec3
    gps_hacc_m: float


def reported_kinematics(
    t: TelemetryView, now: float, stale_s: float, drift_bound_m: float
) -> Kinematics:
    """The motion a FLOCAM reports: the telemetry's, or — telemetry stale or the link
    lost — the last known position only (no velocity for others to dead-reckon), its
    accuracy widened by how far the UAV may have gone since."""
    age = now - t.time_s
    if age > stale_s or not t.link_ok:
        # Growing while it may drift, up to twice the accuracy: a holding autopilot
        # flies on its GPS estimate, whose error wanders within about 2σ.
        drift = min(ALARM_DRIFT_MPS * max(0.0, age), 2.0 * t.gps_hacc_m)
        return Kinematics((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), t.gps_hacc_m + drift_bound_m + drift)
    return Kinematics(t.velocity_ned, t.accel_ned, t.gps_hacc_m)


class ClockCheck:
    """Authenticated frames from other UAVs keep failing the freshness window and none
    pass: a wall clock is wrong (this UAV's or theirs), and they cannot hear each other.
    Old or early base-station commands alone do not count."""

    def __init__(self) -> None:
        self._window: deque[tuple[float, int, int]] = deque()

    def check(self, now: float, rejected_total: int, accepted_total: int) -> str | None:
        """Feed the running totals (peer frames refused as stale/future, FLOCAMs
        accepted); the ALARM reason, or None."""
        window = self._window
        window.append((now, rejected_total, accepted_total))
        while window and now - window[0][0] > CLOCK_CHECK_WINDOW_S:
            window.popleft()
        rejected = window[-1][1] - window[0][1]
        accepted = window[-1][2] - window[0][2]
        if rejected >= CLOCK_CHECK_MIN_REJECTED and accepted == 0:
            return (
                f"clock: {rejected} authenticated UAV frames rejected as stale/future and none "
                f"accepted in {CLOCK_CHECK_WINDOW_S:.0f} s (this UAV's or the senders' wall clock "
                "is wrong: they cannot hear each other)"
            )
        return None


def vehicle_check(
    state: MissionState,
    t: TelemetryView,
    now: float,
    lim: LimitsView,
    mode_check: Callable[[], str | None] | None = None,
) -> str | None:
    """The supervisor's checks of one telemetry snapshot, in order: the flight-controller
    link, stale telemetry, the battery floor, the geofence and altitude band, then
    ``mode_check()`` (the mode watch's verdict while offboard, asked only when all else
    passed in FLYING); the first ALARM reason, or None."""
    S = MissionState
    if not t.link_ok:
        return "vehicle link lost"
    if t.link_silent_s > lim.link_grace_s:
        return (
            f"vehicle link lost (no position for {t.link_silent_s:.2f} s > "
            f"link_grace_s {lim.link_grace_s:g} s)"
        )
    if now - t.time_s > lim.telemetry_stale_s:
        return f"telemetry stale ({now - t.time_s:.2f} s)"
    if state in (S.FLYING, S.AT_START) and t.battery_pct < lim.battery_floor_pct:
        return f"battery {t.battery_pct:.0f}% below floor {lim.battery_floor_pct:.0f}%"
    if state is S.FLYING:
        r = math.hypot(t.position_ned[0], t.position_ned[1])
        alt = -t.position_ned[2]
        if r > lim.geofence_radius_m:
            return f"geofence: {r:.1f} m from origin > {lim.geofence_radius_m} m"
        if not (lim.min_altitude_m <= alt <= lim.max_altitude_m):
            return f"geofence: altitude {alt:.1f} m outside band"
        return mode_check() if mode_check is not None else None
    return None


def alarm_action(alarm_reason: str | None, lim: LimitsView) -> Literal["land", "hold"]:
    """After an ALARM, an airborne UAV lands — or, for a lost link, does what
    ``lost_link_action`` says."""
    if "link" in (alarm_reason or ""):
        return lim.lost_link_action
    return "land"
