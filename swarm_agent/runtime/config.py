"""What one agent needs to run, independent of where it came from (a profile file
or a simulator scenario)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from swarm_agent.core.geo import Origin
from swarm_agent.core.neighbours import Vec2
from swarm_agent.core.params import BehaviourParams

if TYPE_CHECKING:
    from swarm_agent.config.profile import Profile


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """Limits the supervisor enforces; a breach takes the mission to ALARM."""

    geofence_radius_m: float = 500.0
    """Horizontal distance from the origin the UAV may not exceed while flying."""
    min_altitude_m: float = 1.0
    """Lowest altitude above origin allowed while FLYING."""
    max_altitude_m: float = 120.0
    battery_floor_pct: float = 20.0
    telemetry_stale_s: float = 1.0
    """ALARM when the newest telemetry is older than this."""
    link_grace_s: float = 1.0
    """A flight-controller link silent this long (no position) is lost: ALARM; a shorter
    gap is ridden out (the mission goes on; the gap is logged)."""
    lost_link_action: Literal["land", "hold"] = "land"
    ready_timeout_s: float = 60.0
    """How long to wait for the vehicle to be ready (position, home)."""
    command_timeout_s: float = 60.0
    """Take-off and landing must finish within this."""
    alarm_beacon_s: float = math.inf
    """After an ALARM, keep broadcasting the last known state until fresh telemetry shows
    the UAV on the ground (a lost link may leave it hovering) — at most this long."""
    goal_blocked_s: float = 20.0
    """A goal occupied this long by a UAV that does not move counts as blocked."""
    goal_blocked_action: Literal["hold", "land"] = "hold"
    """Hold where it is while the goal is blocked, or land."""


@dataclass(frozen=True, slots=True)
class LogSettings:
    dir: Path | None = None
    """Directory of the per-UAV JSON-lines log; None: no file."""
    console: bool = False
    telemetry_hz: float = 5.0
    log_decisions: bool = True
    flush_interval_s: float = 1.0


@dataclass(frozen=True, slots=True)
class AgentConfig:
    """One UAV's identity, mission, behaviour and limits."""

    uav_id: int
    origin: Origin
    goals_ne: tuple[Vec2, ...]
    params: BehaviourParams = field(default_factory=BehaviourParams)
    flock: int = 0
    auto_start: bool = False
    """Begin flying as soon as hovering at the start, without waiting for START."""
    land_at_end: bool = True
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    logging: LogSettings = field(default_factory=LogSettings)
    setpoint_hz: float = 20.0
    """Offboard setpoint stream rate (PX4 needs > 2 Hz; we keep ≥ 10 Hz)."""
    offboard_warmup_s: float = 1.3
    """Setpoints streamed before offboard is requested (PX4 wants about a second; the
    simulated autopilot a full second from the first setpoint it receives, which arrives
    up to a setpoint period plus the link's delay after streaming starts)."""

    def __post_init__(self) -> None:
        if not self.goals_ne:
            raise ValueError("AgentConfig: at least one goal is needed")
        if self.setpoint_hz < 10.0:
            raise ValueError("AgentConfig: setpoint_hz must be >= 10")


def agent_config_from_profile(profile: Profile) -> AgentConfig:
    """The agent configuration a mission profile describes."""
    o = profile.mission.origin
    s = profile.safety
    lg = profile.logging
    return AgentConfig(
        uav_id=profile.id,
        origin=Origin(float(o.lat_deg), float(o.lon_deg), float(o.alt_amsl_m)),
        goals_ne=tuple(profile.goals_ned()),
        params=profile.behaviour_params(),
        flock=profile.flock,
        auto_start=bool(profile.mission.auto_start),
        land_at_end=bool(profile.mission.land_at_end),
        safety=SafetyLimits(
            geofence_radius_m=float(s.geofence_radius_m),
            min_altitude_m=float(s.min_altitude_m),
            max_altitude_m=float(s.max_altitude_m),
            battery_floor_pct=float(s.battery_floor_pct),
            telemetry_stale_s=float(s.telemetry_stale_s),
            link_grace_s=float(s.link_grace_s),
            lost_link_action=s.lost_link_action,
            ready_timeout_s=float(s.ready_timeout_s),
            alarm_beacon_s=math.inf if s.alarm_beacon_s is None else float(s.alarm_beacon_s),
            goal_blocked_s=float(s.goal_blocked_s),
            goal_blocked_action=s.goal_blocked_action,
        ),
        logging=LogSettings(
            dir=Path(lg.dir), console=bool(lg.console), telemetry_hz=float(lg.telemetry_hz)
        ),
    )
