"""Property tests for the planner: over random scenes the decision stays sane (SPEC §3, §5)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm_agent.core.distances import flight_step_m
from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import Decision, decide
from swarm_agent.core.vec import Vec2, dot, norm

coord = st.floats(-60.0, 60.0, allow_nan=False)
speed = st.floats(-4.0, 4.0, allow_nan=False)
vec = st.tuples(coord, coord)
vel = st.tuples(speed, speed)


@dataclass(frozen=True)
class Scene:
    own: OwnState
    goal: Vec2
    neighbours: list[NeighbourEstimate]
    params: BehaviourParams


@st.composite
def scenes(draw: st.DrawFn) -> Scene:
    params = BehaviourParams(
        max_speed_mps=draw(st.floats(0.3, 4.0)),
        safety_distance_m=draw(st.floats(1.0, 8.0)),
        reaction_distance_m=draw(st.floats(2.0, 20.0)),
        street_width_m=draw(st.floats(0.5, 30.0)),
        min_flock_distance_m=draw(st.floats(0.5, 4.0)),
        flock_range_m=draw(st.one_of(st.none(), st.floats(0.5, 10.0))),
    )
    me = draw(vec)
    my_vel = draw(vel)
    own = OwnState(id=0, position_ne=me, velocity_ne=my_vel, flock=draw(st.integers(0, 2)))
    # Most goals far, some on top of the UAV.
    goal = draw(st.one_of(vec, st.just(me)))
    dt = draw(st.floats(0.0, 1.0))
    my_est = (me[0] + my_vel[0] * dt, me[1] + my_vel[1] * dt)
    neighbours = []
    for i in range(draw(st.integers(0, 12))):
        near = draw(st.booleans())
        if near:
            r = draw(st.floats(0.0, 25.0))
            a = draw(st.floats(0.0, 2.0 * math.pi))
            q = (me[0] + r * math.cos(a), me[1] + r * math.sin(a))
        else:
            q = draw(vec)
        w = draw(vel)
        t = draw(st.floats(0.0, 1.5))
        e = (q[0] + w[0] * t, q[1] + w[1] * t)
        off = (my_est[0] - e[0], my_est[1] - e[1])
        neighbours.append(
            NeighbourEstimate(
                id=i + 1,
                flock=draw(st.integers(0, 2)),
                position_ne=q,
                velocity_ne=w,
                estimated_position_ne=e,
                offset_ne=off,
                distance_m=math.hypot(*off),
            )
        )
    return Scene(own, goal, neighbours, params)


def _finite(d: Decision) -> bool:
    values = [
        *d.waypoint_ne,
        *d.direction_ne,
        d.speed_mps,
        d.flight_step_m,
        d.goal_distance_m,
        d.theta_deg,
        *d.f_rep_ne,
        *d.f_goal_ne,
        *d.f_anti_ne,
        *d.f_members_ne,
        *d.f_flock_goal_ne,
    ]
    return all(math.isfinite(v) for v in values)


PROPS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROPS
@given(scenes())
def test_decision_is_sane(s: Scene) -> None:
    d = decide(s.own, s.goal, s.neighbours, s.params, 0.0)
    assert _finite(d)
    assert 0.0 <= d.speed_mps <= s.params.max_speed_mps
    p = s.own.position_ne
    step = math.dist(d.waypoint_ne, p)
    cap = min(flight_step_m(s.params), d.goal_distance_m)
    assert step <= cap + 1e-9
    assert 0.0 <= d.flight_step_m <= cap + 1e-12
    # Never past the goal: the waypoint's progress along the goal direction ≤ goal distance.
    progress = dot((d.waypoint_ne[0] - p[0], d.waypoint_ne[1] - p[1]), d.f_goal_ne)
    assert progress <= d.goal_distance_m + 1e-9
    n = norm(d.direction_ne)
    assert n == pytest.approx(1.0) or n == 0.0
    for r in d.risky:
        assert 0.0 <= r.risk <= 1.0
    assert 0.0 <= d.theta_deg <= 90.0
    if d.flocking:
        assert d.in_street is not None


@PROPS
@given(scenes())
def test_flocking_never_flies_backwards(s: Scene) -> None:
    own = OwnState(s.own.id, s.own.position_ne, s.own.velocity_ne, flock=1)
    d = decide(own, s.goal, s.neighbours, s.params, 0.0)
    assert d.flocking
    assert dot(d.direction_ne, d.f_flock_goal_ne) >= -1e-12
