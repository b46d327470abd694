"""The places where this planner departs from a literal reading of SPEC §5 to keep
flocks from deadlocking (see AHEAD_COS, REFLECTED_SPEED_FLOOR and SLIDE_STEP_SHARE)."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import (
    AHEAD_COS,
    APPROACH_SHARE,
    APPROACH_SPEED_MPS,
    REFLECTED_SPEED_FLOOR,
    SLIDE_SPEED_MPS,
    SLIDE_STEP_SHARE,
    decide,
)

P = BehaviourParams()  # desired flock distance 7 m, max 12 m


def member(id: int, pos: tuple[float, float], me: tuple[float, float]) -> NeighbourEstimate:
    off = (me[0] - pos[0], me[1] - pos[1])
    return NeighbourEstimate(
        id=id,
        flock=1,
        position_ne=pos,
        velocity_ne=(0.0, 0.0),
        estimated_position_ne=pos,
        offset_ne=off,
        distance_m=math.hypot(*off),
    )


def test_a_member_abreast_a_hair_inside_the_desired_distance_does_not_freeze_me() -> None:
    me = (0.0, 0.0)
    # Beside me (east, a touch ahead: cos θ < AHEAD_COS), 6.95 m away (desired 7 m).
    beside = member(2, (0.3, 6.95), me)
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (40.0, 0.0), [beside], P, 0.0)
    assert d.flight_step_m > 1.0
    assert not d.slid
    # The same member clearly ahead (θ ≈ 45°) blocks the way on (step 0): I slide past it
    # along its tangent, which does not bring us closer.
    ahead = member(2, (4.9, 4.9), me)
    assert math.hypot(4.9, 4.9) < P.desired_flock_distance_m
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (40.0, 0.0), [ahead], P, 0.0)
    assert d.slid
    u = (4.9 / math.hypot(4.9, 4.9), 4.9 / math.hypot(4.9, 4.9))
    assert abs(d.direction_ne[0] * u[0] + d.direction_ne[1] * u[1]) < 1e-9
    assert d.flight_step_m > 1.0
    assert AHEAD_COS < math.cos(math.radians(45))


def test_the_last_of_a_file_of_three_slides_past_the_middle_one_on_its_right() -> None:
    # Flying north in a file: middle member 7 m ahead (desired), leader 14 m ahead. The
    # leader pulls me straight through the middle one, which blocks my step (0).
    me = (0.0, 0.0)
    members = [member(2, (7.0, 0.0), me), member(3, (14.0, 0.0), me)]
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (60.0, 0.0), members, P, 0.0)
    assert d.slid
    assert d.direction_ne[1] > 0.99  # east: the right-hand side of the middle one
    assert d.flight_step_m > SLIDE_STEP_SHARE * 2.0
    # Slides are slow (max speed 2 m/s here).
    assert P.max_speed_mps > SLIDE_SPEED_MPS
    assert d.speed_mps == SLIDE_SPEED_MPS
    # Not sliding: full speed.
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (60.0, 0.0), members[1:], P, 0.0)
    assert not d.slid
    assert d.speed_mps == P.max_speed_mps


def test_no_slide_while_avoiding_a_collision() -> None:
    me = (0.0, 0.0)
    other = NeighbourEstimate(
        id=9,
        flock=0,
        position_ne=(0.0, 9.0),
        velocity_ne=(0.0, -1.0),
        estimated_position_ne=(0.0, 8.0),
        offset_ne=(0.0, -8.0),
        distance_m=8.0,
    )
    d = decide(
        OwnState(1, me, (0.0, 0.0), flock=1),
        (60.0, 0.0),
        [member(2, (6.0, 0.0), me), other],
        P,
        0.0,
    )
    assert d.risky
    assert not d.slid


def test_a_leader_pulled_straight_back_still_creeps_forward() -> None:
    # A line: leader (me) ahead, the last member 14 m behind pulls me straight back.
    me = (20.0, 0.0)
    members = [member(2, (13.5, 0.0), me), member(3, (6.0, 0.0), me)]
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (60.0, 0.0), members, P, 0.0)
    assert d.reflected
    assert d.direction_ne[0] > 0.99  # forward, towards the goal
    assert d.speed_mps >= REFLECTED_SPEED_FLOOR * P.max_speed_mps - 1e-9
    assert d.speed_mps < 0.5 * P.max_speed_mps  # still much slower: the flock waits


def test_a_member_coming_my_way_takes_its_share_of_the_gap() -> None:
    # A member 8.5 m dead ahead (desired 7 m): the step to the desired distance is 1.5 m;
    # when that member flies towards me it closes the gap too, so I take only my share.
    me = (0.0, 0.0)
    still = member(2, (8.5, 0.0), me)
    coming = NeighbourEstimate(
        id=2,
        flock=1,
        position_ne=(8.5, 0.0),
        velocity_ne=(-1.0, 0.0),
        estimated_position_ne=(8.5, 0.0),
        offset_ne=(-8.5, 0.0),
        distance_m=8.5,
    )
    going = NeighbourEstimate(
        id=2,
        flock=1,
        position_ne=(8.5, 0.0),
        velocity_ne=(1.0, 0.0),
        estimated_position_ne=(8.5, 0.0),
        offset_ne=(-8.5, 0.0),
        distance_m=8.5,
    )
    own = OwnState(1, me, (0.0, 0.0), flock=1)
    steps = [decide(own, (40.0, 0.0), [m], P, 0.0).flight_step_m for m in (still, coming, going)]
    assert steps[0] == pytest.approx(1.5)
    assert steps[1] == pytest.approx(1.5 * APPROACH_SHARE)
    assert steps[2] == pytest.approx(1.5)  # flying away: the whole gap is mine
    assert APPROACH_SPEED_MPS < 1.0


def test_a_slide_never_points_away_from_the_goal() -> None:
    # Found by hypothesis: blocked by member 3 dead ahead (north), the right-hand side
    # (east) points away from the flock goal (south of east): no slide that way.
    own = OwnState(0, (-4.0, 0.0), (0.0, 0.0), flock=1)
    blocker = member(3, (0.0, 0.0), own.position_ne)
    behind = member(1, (-1.0, 0.0), own.position_ne)
    params = BehaviourParams(
        max_speed_mps=1.0, safety_distance_m=1.0, reaction_distance_m=2.0, street_width_m=1.0
    )
    d = decide(own, (0.0, -1.0), [behind, blocker], params, 0.0)
    assert not d.slid
    assert d.direction_ne[0] * d.f_flock_goal_ne[0] + d.direction_ne[1] * d.f_flock_goal_ne[1] >= 0
