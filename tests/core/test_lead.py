"""The planner's lead time (core/lead.py): where the UAV will be when a setpoint acts."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.lead import AUTOPILOT_LAG_S, MAX_LEAD_S, planning_lead_s, predicted_own
from swarm_agent.core.neighbours import NeighbourEstimate
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import decide


def test_lead_is_telemetry_age_plus_wait_for_the_next_setpoint() -> None:
    # Telemetry from 0.04 s ago, the next setpoint goes out in 0.07 s.
    lead = planning_lead_s(10.00, 10.04, 10.11, 0.1)
    assert lead == pytest.approx(0.04 + 0.07 + AUTOPILOT_LAG_S)


def test_unknown_or_implausible_next_setpoint_waits_one_period() -> None:
    assert planning_lead_s(5.0, 5.0, None, 0.1) == pytest.approx(0.1 + AUTOPILOT_LAG_S)
    # In the past (the stream is off) or more than a period away: a whole period.
    assert planning_lead_s(5.0, 5.0, 4.0, 0.1) == pytest.approx(0.1 + AUTOPILOT_LAG_S)
    assert planning_lead_s(5.0, 5.0, 7.0, 0.1) == pytest.approx(0.1 + AUTOPILOT_LAG_S)


def test_lead_is_capped_and_never_negative() -> None:
    assert planning_lead_s(0.0, 30.0, None, 0.1) == MAX_LEAD_S  # stale telemetry
    # Telemetry stamped after now (another clock's rounding): age 0, not negative.
    assert planning_lead_s(1.2, 1.0, 1.0, 0.1) == pytest.approx(AUTOPILOT_LAG_S)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((0.0, 0.0, None, 0.0), "setpoint_period_s"),
        ((0.0, 0.0, None, math.nan), "setpoint_period_s"),
        ((math.nan, 0.0, None, 0.1), "finite"),
        ((0.0, math.inf, None, 0.1), "finite"),
    ],
)
def test_bad_lead_inputs_are_named(
    args: tuple[float, float, float | None, float], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        planning_lead_s(*args)


def test_predicted_own_flies_straight_on() -> None:
    own = predicted_own(7, (1.0, 2.0), (2.0, -1.0), 3, 0.25)
    assert own.id == 7 and own.flock == 3
    assert own.position_ne == pytest.approx((1.5, 1.75))
    assert own.velocity_ne == (2.0, -1.0)
    with pytest.raises(ValueError, match="lead_s"):
        predicted_own(7, (0.0, 0.0), (0.0, 0.0), 0, -0.1)


def _member(
    own_pos: tuple[float, float], at: tuple[float, float], p: BehaviourParams
) -> NeighbourEstimate:
    # A hovering flock member: its estimate is where it is.
    d = (own_pos[0] - at[0], own_pos[1] - at[1])
    return NeighbourEstimate(
        id=2,
        flock=1,
        position_ne=at,
        velocity_ne=(0.0, 0.0),
        estimated_position_ne=at,
        offset_ne=d,
        distance_m=math.hypot(*d),
    )


@pytest.mark.parametrize("lead", [0.0, 0.1, 0.25])
def test_a_step_cut_short_by_a_member_ends_at_the_same_point_whatever_the_lead(lead: float) -> None:
    # The lead moves the start of the step, not the point where a member ahead stops it:
    # the UAV still stops at the desired distance behind the member.
    p = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0)
    member_at = (8.5, 0.0)  # 1.5 m short of the desired 7 m: the step is cut to 1.0–1.5 m
    own = predicted_own(1, (0.0, 0.0), (2.0, 0.0), 1, lead)
    d = decide(own, (40.0, 0.0), [_member(own.position_ne, member_at, p)], p, 0.0)
    assert d.waypoint_ne[0] == pytest.approx(member_at[0] - p.desired_flock_distance_m, abs=1e-9)
