"""Where the UAV will be when a decision takes effect: the planner's lead time.

The planner's waypoint is ``p + flight_step·n`` (SPEC §3.9), and the flight step is
long enough for the flight controller to keep ``max_speed`` *if* ``p`` is where the
vehicle is when the setpoint arrives. It is not: the position comes from telemetry
that is up to one telemetry period old, and the setpoint waits up to one setpoint
period in the agent before it is sent. At 2 m/s those 0.1–0.2 s are 0.2–0.4 m of a
2.05 m step, inside the distance the controller needs to stay at cruise, and a lone
UAV cruised 8–9 % slow. Planning from the position predicted for the moment the
setpoint is sent fixes the lag and keeps the meaning of the step: the waypoint is
still one flight step beyond where the UAV will be, and a step cut short by a flock
member or the goal still ends at the same point (the distance to it is measured from
the predicted position too).

Pure: no clock, no I/O; the times are the caller's.
"""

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
