"""The velocity feed-forward sent with a position setpoint, from the planned step. Pure;
imports ``core.distances`` and the standard library only.

More in docs/modules.md."""

from __future__ import annotations

import math

from swarm_agent.core.distances import braking_distance_m

#: PX4's horizontal position gain ``MPC_XY_P`` (its default), 1/s.
PX4_XY_POSITION_GAIN = 0.95
_BISECTIONS = 40


def stopping_speed_mps(
    distance_m: float, accel_mps2: float, jerk_mps3: float, period_s: float
) -> float:
    """The largest speed from which the UAV, reacting one ``period_s`` late, still stops
    within ``distance_m`` (braking with ``accel_mps2`` reached at ``jerk_mps3``)."""
    if not distance_m > 0:
        return 0.0

    def need(v: float) -> float:
        return braking_distance_m(v, accel_mps2, jerk_mps3) + v * period_s

    lo, hi = 0.0, 1.0
    while need(hi) <= distance_m:
        lo, hi = hi, 2.0 * hi
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if need(mid) <= distance_m:
            lo = mid
        else:
            hi = mid
    return lo


def feedforward_ne(
    step_ne: tuple[float, float],
    speed_mps: float,
    accel_mps2: float,
    jerk_mps3: float,
    period_s: float,
    position_gain: float = PX4_XY_POSITION_GAIN,
) -> tuple[float, float]:
    """Velocity feed-forward (north, east), m/s, for a waypoint ``step_ne`` ahead flown at
    no more than ``speed_mps``; the waypoint is held for ``period_s`` (the planner's)."""
    s = math.hypot(step_ne[0], step_ne[1])
    if s < 1e-6 or not speed_mps > 0:
        return (0.0, 0.0)
    if braking_distance_m(speed_mps, accel_mps2, jerk_mps3) + speed_mps * period_s <= s:
        v_plan = speed_mps  # the full flight step (most ticks): no search
    else:
        v_plan = stopping_speed_mps(s, accel_mps2, jerk_mps3, period_s)
    v_ff = v_plan - position_gain * max(0.0, s - v_plan * period_s)
    if v_ff <= 0.0:
        return (0.0, 0.0)
    return (v_ff * step_ne[0] / s, v_ff * step_ne[1] / s)
