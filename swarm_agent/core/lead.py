"""Where the UAV will be when a decision takes effect: the planner's lead time.

More in docs/modules.md."""

from __future__ import annotations

import math

from swarm_agent.core.neighbours import OwnState, Vec2

__all__ = ["AUTOPILOT_LAG_S", "MAX_LEAD_S", "planning_lead_s", "predicted_own"]

#: The autopilot's own share of the lag (s), added to the agent's: a setpoint acts at the
#: next cycle of the position loop, whose braking plan keeps a margin on the jerk limit
#: (docs/decisions.md, #12, with the measurement that chose 0.05 s).
AUTOPILOT_LAG_S = 0.05

#: The lead is never longer than this (s): telemetry older than that is a fault the
#: supervisor deals with (``telemetry_stale_s``), not something to extrapolate over.
MAX_LEAD_S = 0.5


def planning_lead_s(
    telemetry_time_s: float,
    now: float,
    next_setpoint_s: float | None,
    setpoint_period_s: float,
) -> float:
    """Seconds from the telemetry sample to the moment the next setpoint acts: its age
    at ``now``, plus the wait until ``next_setpoint_s`` (one whole ``setpoint_period_s``
    when that is unknown or not within one period of ``now``), plus
    :data:`AUTOPILOT_LAG_S`; at most :data:`MAX_LEAD_S`."""
    if not (math.isfinite(setpoint_period_s) and setpoint_period_s > 0.0):
        raise ValueError(f"setpoint_period_s: must be > 0, got {setpoint_period_s!r}")
    if not (math.isfinite(telemetry_time_s) and math.isfinite(now)):
        raise ValueError(f"times must be finite, got telemetry {telemetry_time_s!r}, now {now!r}")
    age = max(0.0, now - telemetry_time_s)
    wait = setpoint_period_s
    if next_setpoint_s is not None and math.isfinite(next_setpoint_s):
        ahead = next_setpoint_s - now
        if 0.0 <= ahead <= setpoint_period_s:
            wait = ahead
    return min(age + wait + AUTOPILOT_LAG_S, MAX_LEAD_S)


def predicted_own(
    uav_id: int, position_ne: Vec2, velocity_ne: Vec2, flock: int, lead_s: float
) -> OwnState:
    """The own state ``lead_s`` seconds on, flying straight at ``velocity_ne``."""
    if not (math.isfinite(lead_s) and lead_s >= 0.0):
        raise ValueError(f"lead_s: must be finite and >= 0, got {lead_s!r}")
    vx, vy = velocity_ne
    return OwnState(
        id=uav_id,
        position_ne=(position_ne[0] + vx * lead_s, position_ne[1] + vy * lead_s),
        velocity_ne=velocity_ne,
        flock=flock,
    )
