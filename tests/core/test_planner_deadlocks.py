"""The two places where this planner departs from a literal reading of SPEC §5 to
keep flocks from deadlocking (see AHEAD_COS and REFLECTED_SPEED_FLOOR)."""

from __future__ import annotations

import math

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import AHEAD_COS, REFLECTED_SPEED_FLOOR, decide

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
    # The same member clearly ahead (θ ≈ 45°) does limit the step to 0.
    ahead = member(2, (4.9, 4.9), me)
    assert math.hypot(4.9, 4.9) < P.desired_flock_distance_m
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (40.0, 0.0), [ahead], P, 0.0)
    assert d.flight_step_m == 0.0
    assert AHEAD_COS < math.cos(math.radians(45))


def test_a_leader_pulled_straight_back_still_creeps_forward() -> None:
    # A line: leader (me) ahead, the last member 14 m behind pulls me straight back.
    me = (20.0, 0.0)
    members = [member(2, (13.5, 0.0), me), member(3, (6.0, 0.0), me)]
    d = decide(OwnState(1, me, (0.0, 0.0), flock=1), (60.0, 0.0), members, P, 0.0)
    assert d.reflected
    assert d.direction_ne[0] > 0.99  # forward, towards the goal
    assert d.speed_mps >= REFLECTED_SPEED_FLOOR * P.max_speed_mps - 1e-9
    assert d.speed_mps < 0.5 * P.max_speed_mps  # still much slower: the flock waits
