"""Dynamic flocks (issue #19): who joins whom, who leaves and when, without an event loop."""

from __future__ import annotations

import math

import pytest
from estimates import estimate
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.dynamic_flock import (
    COURTESY_S,
    DYNAMIC_FLOCK_BASE,
    DynamicFlock,
    _to_way,
    dynamic_flock_id,
    is_dynamic,
    shared_stretch_m,
)
from swarm_agent.core.neighbours import NeighbourEstimate, Vec2
from swarm_agent.core.params import BehaviourParams

P = BehaviourParams(flocking="dynamic", flock_range_m=5.0)  # max flock distance 12 m
FLYING = 3


def nb(
    id: int,
    pos: Vec2,
    goal: Vec2,
    *,
    flock: int = 0,
    vel: Vec2 = (0.0, 0.0),
    me: Vec2 = (0.0, 0.0),
    state: int = FLYING,
) -> NeighbourEstimate:
    return estimate(id, pos, me, vel=vel, goal=goal, state=state, flock=flock)


def test_parallel_ways_share_their_whole_length_crossing_ways_none() -> None:
    assert shared_stretch_m((0, 0), (0, 100), (6, 0), (6, 80), 12.0) == pytest.approx(
        80.0 + math.sqrt(12**2 - 6**2), abs=0.02
    )
    # One behind the other on the same way: all of it (ways, not instants).
    assert shared_stretch_m((0, 0), (0, 100), (0, -10), (0, 100), 12.0) == pytest.approx(100.0)
    # Crossing at right angles: near each other only around the crossing.
    assert shared_stretch_m((0, -50), (0, 50), (-50, 0), (50, 0), 12.0) == 0.0
    # A fork: from 6 m apart, 0.1 rad apart, they part where the gap reaches 12 m.
    s = shared_stretch_m((0, 0), (0, 200), (6, 0), (6 + 200 * math.tan(0.1), 200), 12.0)
    assert 55.0 < s < 62.0


@given(
    st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
    st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
    st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
    st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
)
def test_along_the_shared_stretch_my_way_stays_within_the_radius_of_theirs(
    pi: Vec2, gi: Vec2, pj: Vec2, gj: Vec2
) -> None:
    s = shared_stretch_m(pi, gi, pj, gj, 12.0)
    d = math.dist(pi, gi)
    assert 0.0 <= s <= d + 1e-9
    if s == 0.0:
        return
    for k in range(11):
        t = s * k / 10.0
        q = (pi[0] + (gi[0] - pi[0]) * t / d, pi[1] + (gi[1] - pi[1]) * t / d) if d else pi
        assert _to_way(q, pj, gj) <= 12.0 + 1e-6


def test_two_on_a_shared_way_propose_then_join_the_lower_ids_flock() -> None:
    a, b = DynamicFlock(3), DynamicFlock(7)
    me_a, me_b = (0.0, 0.0), (6.0, -4.0)
    goal_a, goal_b = (0.0, 150.0), (8.0, 150.0)
    ua = a.update(0.0, me_a, (0.0, 2.0), goal_a, [nb(7, me_b, goal_b, me=me_a)], P)
    ub = b.update(0.0, me_b, (0.0, 2.0), goal_b, [nb(3, me_a, goal_a, me=me_b)], P)
    # A proposal each, named by the lower id, not yet flown with (nobody announces it).
    assert ua.announce == ub.announce == dynamic_flock_id(3) == DYNAMIC_FLOCK_BASE | 3
    assert ua.flock == ub.flock == 0
    # Each hears the other's proposal: both fly in flock 3 from now on.
    f = ua.announce
    ua = a.update(1.0, me_a, (0.0, 2.0), goal_a, [nb(7, me_b, goal_b, flock=f, me=me_a)], P)
    ub = b.update(1.0, me_b, (0.0, 2.0), goal_b, [nb(3, me_a, goal_a, flock=f, me=me_b)], P)
    assert ua.flock == ub.flock == f and is_dynamic(f)
    assert ua.mates == {7} and ub.mates == {3}
    assert [e for e, _ in ua.notes] == ["flock_join"]


def test_ways_that_only_cross_do_not_join() -> None:
    a = DynamicFlock(1)
    u = a.update(0.0, (0.0, -8.0), (0.0, 2.0), (0.0, 100.0), [nb(2, (-8.0, 0.0), (100.0, 0.0))], P)
    assert u.announce == 0 and u.flock == 0 and not u.notes
    # Nor a UAV flying the other way along the same line, nor one that is not FLYING.
    u = a.update(0.0, (0.0, 0.0), (0.0, 2.0), (0.0, 100.0), [nb(2, (5.0, 10.0), (5.0, -100.0))], P)
    assert u.announce == 0
    u = a.update(
        0.0, (0.0, 0.0), (0.0, 2.0), (0.0, 100.0), [nb(2, (5.0, 0.0), (5.0, 100.0), state=4)], P
    )
    assert u.announce == 0


def test_a_fixed_flock_takes_nobody_in() -> None:
    a = DynamicFlock(1)
    u = a.update(
        0.0, (0.0, 0.0), (0.0, 2.0), (0.0, 100.0), [nb(2, (5.0, 0.0), (5.0, 100.0), flock=4)], P
    )
    assert u.announce == 0


def _joined(a: DynamicFlock, me: Vec2, goal: Vec2, other: NeighbourEstimate) -> int:
    a.update(0.0, me, (0.0, 2.0), goal, [other], P)
    f = a.announce
    u = a.update(
        0.5,
        me,
        (0.0, 2.0),
        goal,
        [nb(other.id, other.position_ne, other.goal_ne or goal, flock=f, me=me)],
        P,
    )
    assert u.flock == f != 0
    return f


def test_a_member_leaves_where_its_way_turns_off_and_does_not_avoid_the_flock_meanwhile() -> None:
    a = DynamicFlock(2)
    f = _joined(a, (0.0, 0.0), (0.0, 150.0), nb(1, (7.0, 0.0), (7.0, 150.0)))
    # Its next goal lies 60° to the right: the way turns off, it leaves.
    me, goal = (0.0, 60.0), (-80.0, 110.0)
    member = nb(1, (7.0, 60.0), (7.0, 150.0), flock=f, vel=(0.0, 2.0), me=me)
    u = a.update(30.0, me, (-1.6, 1.0), goal, [member], P)
    assert u.announce == 0 and u.flock == 0
    (event, fields) = u.notes[0]
    assert event == "flock_leave" and "turns off" in fields["reason"]
    # Flying apart, its former member is not avoided (a clean leave) ...
    assert u.excluded == {1} and u.mates == {1}
    # ... but it is as soon as they close again, and after COURTESY_S anyway.
    closing = nb(1, (7.0, 60.0), (7.0, 150.0), vel=(-3.0, 0.0), me=me)
    assert a.update(31.0, me, (0.0, 0.0), goal, [closing], P).excluded == frozenset()
    apart = nb(1, (7.0, 80.0), (7.0, 150.0), vel=(0.0, 2.0), me=(-10.0, 70.0))
    late = a.update(30.0 + COURTESY_S + 0.1, (-10.0, 70.0), (-1.6, 1.0), goal, [apart], P)
    assert late.excluded == frozenset()


def test_a_member_near_its_goal_flies_in_alone() -> None:
    a = DynamicFlock(2)
    f = _joined(a, (0.0, 0.0), (0.0, 150.0), nb(1, (7.0, 0.0), (7.0, 150.0)))
    me = (0.0, 140.0)
    u = a.update(
        70.0, me, (0.0, 2.0), (0.0, 150.0), [nb(1, (7.0, 140.0), (7.0, 150.0), flock=f, me=me)], P
    )
    assert u.flock == 0 and "goal is near" in u.notes[0][1]["reason"]


def test_a_full_flock_takes_no_more_and_an_overfull_one_sheds_its_highest_ids() -> None:
    p3 = P.replace(flock_size_max=3)
    f = dynamic_flock_id(1)
    me = (0.0, 0.0)
    members = [nb(k, (7.0 * k, 0.0), (7.0 * k, 150.0), flock=f, me=me) for k in (1, 2, 3)]
    a = DynamicFlock(9)
    assert a.update(0.0, me, (0.0, 2.0), (0.0, 150.0), members, p3).announce == 0
    # Four in it at once (proposals crossed): the one with the highest id drops out.
    b = DynamicFlock(4)
    b.announce, b.confirmed = f, True
    u = b.update(0.0, me, (0.0, 2.0), (0.0, 150.0), members, p3)
    assert u.flock == 0 and "flock full" in u.notes[0][1]["reason"]
    c = DynamicFlock(2)
    others = [m for m in members if m.id != 2] + [nb(4, (28.0, 0.0), (28.0, 150.0), flock=f, me=me)]
    c.announce = f
    assert c.update(0.0, me, (0.0, 2.0), (0.0, 150.0), others, p3).flock == f


def test_membership_rides_out_a_missed_message() -> None:
    """The flock holds while any member is in the table (the neighbour ttl spans lost
    messages); only when none is heard does the member leave."""
    a = DynamicFlock(2)
    f = _joined(a, (0.0, 0.0), (0.0, 150.0), nb(1, (7.0, 0.0), (7.0, 150.0)))
    me = (0.0, 10.0)
    stale = nb(1, (7.0, 10.0), (7.0, 150.0), flock=f, me=me)
    for k in range(20):
        assert a.update(1.0 + 0.1 * k, me, (0.0, 2.0), (0.0, 150.0), [stale], P).flock == f
    u = a.update(3.5, me, (0.0, 2.0), (0.0, 150.0), [], P)
    assert u.flock == 0 and u.notes[0][1]["reason"] == "no member heard"


def test_flocking_names_its_allowed_values_and_ranges() -> None:
    with pytest.raises(ValueError, match="flocking: must be one of 'fixed', 'dynamic'"):
        BehaviourParams(flocking="sometimes")
    with pytest.raises(ValueError, match="flock_size_max"):
        BehaviourParams(flock_size_max=1)
    with pytest.raises(ValueError, match="flock_join_angle_deg"):
        BehaviourParams(flock_join_angle_deg=95.0)
    assert BehaviourParams(flock_range_m=5.0).join_shared_m == pytest.approx(36.0)
    with pytest.raises(ValueError, match="UAV id"):
        dynamic_flock_id(DYNAMIC_FLOCK_BASE)
