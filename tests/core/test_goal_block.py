"""GoalBlockWatch: a goal occupied by a UAV that does not move."""

from __future__ import annotations

import pytest

from swarm_agent.core.goal_block import GoalBlockWatch
from swarm_agent.core.neighbours import NeighbourEstimate

GOAL = (20.0, 0.0)


def _n(
    uid: int, pos: tuple[float, float], vel: tuple[float, float] = (0.0, 0.0), flock: int = 0
) -> NeighbourEstimate:
    return NeighbourEstimate(
        id=uid,
        flock=flock,
        position_ne=pos,
        velocity_ne=vel,
        estimated_position_ne=pos,
        offset_ne=(0.0, 0.0),
        distance_m=10.0,
    )


def _feed(w: GoalBlockWatch, ticks: int, neighbours, t0: float = 0.0, **kw):  # type: ignore[no-untyped-def]
    events = []
    for k in range(ticks):
        ev = w.update(t0 + 0.1 * k, kw.get("goal", GOAL), kw.get("flock", 0), neighbours, False)
        if ev is not None:
            events.append((round(t0 + 0.1 * k, 3), ev))
    return events


def test_a_hovering_uav_on_the_goal_blocks_it_after_the_timeout_and_once() -> None:
    w = GoalBlockWatch(after_s=5.0, radius_m=5.0)
    events = _feed(w, 100, [_n(7, (21.0, 1.0), (0.2, -0.1))])
    assert len(events) == 1
    t, ev = events[0]
    assert t == pytest.approx(5.0)
    assert ev.kind == "blocked" and ev.blocker_id == 7
    assert ev.blocker_distance_m == pytest.approx(2**0.5)
    assert w.blocked


def test_it_clears_when_the_occupant_leaves() -> None:
    w = GoalBlockWatch(after_s=5.0, radius_m=5.0)
    _feed(w, 60, [_n(7, (21.0, 0.0))])
    events = _feed(w, 3, [_n(7, (30.0, 0.0), (2.0, 0.0))], t0=6.0)
    assert [e.kind for _, e in events] == ["cleared"]
    assert not w.blocked and w.blocker_id is None


def test_passing_through_moving_flock_members_and_far_uavs_do_not_block() -> None:
    w = GoalBlockWatch(after_s=5.0, radius_m=5.0)
    assert _feed(w, 100, [_n(7, (21.0, 0.0), (2.0, 0.0))]) == []  # flying through
    assert _feed(w, 100, [_n(8, (26.0, 0.0))]) == []  # hovering outside the radius
    assert _feed(w, 100, [_n(9, (20.0, 0.0), flock=3)], flock=3) == []  # my flock
    # A UAV of another flock does block a flock member's goal.
    assert len(_feed(w, 100, [_n(9, (20.0, 0.0), flock=4)], flock=3)) == 1


def test_an_interruption_restarts_the_clock_and_arrival_or_a_new_goal_resets() -> None:
    w = GoalBlockWatch(after_s=5.0, radius_m=5.0)
    occupant = [_n(7, (20.0, 0.0))]
    assert _feed(w, 40, occupant) == []  # 3.9 s
    assert _feed(w, 1, [], t0=4.0) == []  # gone for a tick
    events = _feed(w, 60, occupant, t0=4.1)
    assert events and events[0][0] == pytest.approx(9.1)
    assert w.update(11.0, GOAL, 0, occupant, True) is not None  # arrived: cleared
    assert not w.blocked
    _feed(w, 60, occupant, t0=12.0)
    assert w.blocked
    ev = w.update(20.0, (40.0, 0.0), 0, occupant, False)  # next goal
    assert ev is not None and ev.kind == "cleared"


def test_the_watch_rests_while_the_uav_is_far_from_its_goal() -> None:
    w = GoalBlockWatch(after_s=5.0, radius_m=5.0, watch_within_m=15.0)
    occupant = [_n(7, (20.0, 0.0))]
    for k in range(100):  # 10 s, 40 m away: the occupant may leave before it arrives
        assert w.update(0.1 * k, GOAL, 0, occupant, False, goal_distance_m=40.0) is None
    events = [w.update(10.0 + 0.1 * k, GOAL, 0, occupant, False, 12.0) for k in range(60)]
    assert [e.kind for e in events if e is not None] == ["blocked"]
    assert events.index(next(e for e in events if e is not None)) == 50  # 5 s once near


def test_bad_parameters() -> None:
    with pytest.raises(ValueError, match="after_s"):
        GoalBlockWatch(after_s=0.0, radius_m=5.0)
    with pytest.raises(ValueError, match="radius_m"):
        GoalBlockWatch(after_s=1.0, radius_m=float("nan"))
    with pytest.raises(ValueError, match="watch_within_m"):
        GoalBlockWatch(after_s=1.0, radius_m=5.0, watch_within_m=0.0)
