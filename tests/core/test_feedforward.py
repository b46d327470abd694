"""The velocity feed-forward: with PX4's P loop on top it commands the set speed at the
full flight step, and no more than the stopping speed when the step is shortened."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.distances import braking_distance_m, flight_step_m
from swarm_agent.core.feedforward import (
    PX4_XY_POSITION_GAIN,
    feedforward_ne,
    stopping_speed_mps,
)
from swarm_agent.core.params import BehaviourParams

K = PX4_XY_POSITION_GAIN


def ff(step: tuple[float, float], speed: float, p: BehaviourParams) -> tuple[float, float]:
    return feedforward_ne(step, speed, p.max_accel_mps2, p.jerk_mps3, p.planner_period_s)


def commanded(step_m: float, ff_mps: float, covered_m: float) -> float:
    """What PX4's position loop commands (before its speed cap) once the UAV has covered
    ``covered_m`` of the step."""
    return K * (step_m - covered_m) + ff_mps


@pytest.mark.parametrize("speed", [1.0, 2.0, 3.0])
def test_at_the_full_flight_step_the_set_speed_is_commanded_over_the_whole_hold(
    speed: float,
) -> None:
    p = BehaviourParams(max_speed_mps=speed)
    s = flight_step_m(p)
    v = math.hypot(*ff((s, 0.0), speed, p))
    # From the planner tick until the next (the waypoint is held a planner period).
    held = speed * p.planner_period_s
    assert commanded(s, v, 0.0) >= speed
    assert commanded(s, v, held) >= speed - 1e-6
    if speed <= 2.0:
        # Here PX4's P loop alone commanded less than the set speed (the speed loss).
        assert v > 0.0 and commanded(s, v, held) == pytest.approx(speed, abs=1e-6)
        assert commanded(s, 0.0, held) < 0.95 * speed
    else:
        # A longer step (braking distance grows with the square): the P loop saturates.
        assert v == 0.0


def test_the_feed_forward_points_along_the_step() -> None:
    p = BehaviourParams()
    s = flight_step_m(p)
    n, e = ff((-s * 0.6, s * 0.8), 2.0, p)
    assert math.hypot(n, e) > 0
    assert n / math.hypot(n, e) == pytest.approx(-0.6) and e / math.hypot(n, e) == pytest.approx(
        0.8
    )


def test_no_step_or_no_speed_no_feed_forward() -> None:
    p = BehaviourParams()
    assert ff((0.0, 0.0), 2.0, p) == (0.0, 0.0)
    assert ff((2.0, 0.0), 0.0, p) == (0.0, 0.0)
    # A step far longer than needed: PX4's P loop alone saturates.
    assert ff((10.0, 0.0), 2.0, p) == (0.0, 0.0)


def test_stopping_speed_inverts_the_braking_distance() -> None:
    p = BehaviourParams()
    for v in (0.3, 1.0, 2.0, 4.0):
        d = braking_distance_m(v, p.max_accel_mps2, p.jerk_mps3) + v * p.planner_period_s
        got = stopping_speed_mps(d, p.max_accel_mps2, p.jerk_mps3, p.planner_period_s)
        assert got == pytest.approx(v, rel=1e-6)
    assert stopping_speed_mps(0.0, 2.0, 2.0, 0.1) == 0.0


@given(
    share=st.floats(0.01, 0.999),
    speed=st.floats(0.5, 4.0),
)
def test_a_shortened_step_is_flown_at_no_more_than_its_stopping_speed(
    share: float, speed: float
) -> None:
    """SPEC §3.9 kept: the UAV can still stop at a waypoint the guard pulled in (a
    blocking neighbour) — by the end of the planner period, when the next decision
    takes over, the command is down to the speed it can stop from."""
    p = BehaviourParams(max_speed_mps=speed)
    s = share * flight_step_m(p)
    v = math.hypot(*ff((s, 0.0), speed, p))
    stop = stopping_speed_mps(s, p.max_accel_mps2, p.jerk_mps3, p.planner_period_s)
    v_plan = min(speed, stop)
    end = commanded(s, v, v_plan * p.planner_period_s)
    assert end <= max(v_plan, K * (s - v_plan * p.planner_period_s)) + 1e-9
    assert v <= speed
