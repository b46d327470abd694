"""The crowd guard (speed adaptation, further right turns, braking): beyond the seed's
turning-only avoidance, SPEC §5.9. Pure: no event loop, no simulator."""

from __future__ import annotations

import math

import pytest
from estimates import estimate as nb
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm_agent.core import crowd
from swarm_agent.core.distances import braking_distance_m
from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import decide
from swarm_agent.core.vec import Vec2

P = BehaviourParams()  # 2 m/s, safety 5, reaction 10, GPS 1σ 1 m


def me(pos: Vec2 = (0.0, 0.0), vel: Vec2 = (0.0, 0.0), id: int = 1, flock: int = 0) -> OwnState:
    return OwnState(id=id, position_ne=pos, velocity_ne=vel, flock=flock, gps_hacc_m=1.0)


@pytest.mark.parametrize("v", [0.05, 0.3, 0.9, 1.1, 2.0, 3.0, 6.0])
def test_stop_speed_inverts_braking_plus_latency(v: float) -> None:
    d = braking_distance_m(v, P.max_accel_mps2, P.jerk_mps3) + v * crowd.LATENCY_S
    assert crowd.stop_speed(d, P) == pytest.approx(v, rel=1e-6)


def test_stop_speed_edges() -> None:
    assert crowd.stop_speed(0.0, P) == 0.0
    assert crowd.stop_speed(-3.0, P) == 0.0
    assert crowd.stop_speed(math.inf, P) == math.inf
    speeds = [crowd.stop_speed(d / 10, P) for d in range(1, 100)]
    assert speeds == sorted(speeds)


def test_no_neighbour_near_leaves_the_seed_decision_alone() -> None:
    far = nb(2, (0.0, 40.0))
    d = decide(me(), (40.0, 0.0), [far], P, 0.0)
    assert d.speed_mps == P.max_speed_mps and d.speed_rule == "" and d.speed_limited_by is None


def test_squeezed_between_two_risky_neighbours_slows() -> None:
    # Two hovering UAVs ahead-left and ahead-right, 8.3 m away: the way between is
    # narrower than twice (safety distance + GPS 2σ of both), so it may not fly on at 2 m/s.
    left, right = nb(2, (7.5, -3.5)), nb(3, (7.5, 3.5))
    d = decide(me(), (40.0, 0.0), [left, right], P, 0.0)
    assert d.speed_mps < P.max_speed_mps
    assert d.speed_limited_by in (2, 3)
    assert d.speed_rule in ("slow", "stop")
    log = d.to_log_dict()
    assert log["speed_rule"] == d.speed_rule and log["speed_limited_by"] == d.speed_limited_by


def test_closing_too_fast_brakes_to_hold() -> None:
    # 9 m apart, both at 2 m/s towards each other: the margin (5 + 2.83) leaves 1.2 m,
    # half of it mine, far less than my 2.9 m to stop from 2 m/s: brake, hold here.
    other = nb(2, (9.0, 0.0), vel=(-2.0, 0.0))
    d = decide(me(vel=(2.0, 0.0)), (40.0, 0.0), [other], P, 0.0)
    assert d.speed_rule == "stop"
    assert d.flight_step_m == 0.0
    assert d.waypoint_ne == pytest.approx((0.0, 0.0))
    assert d.speed_limited_by == 2


def test_blocked_way_turns_further_right_before_it_slows() -> None:
    # A hovering UAV straight ahead at 9 m and hovering at 0 velocity myself: the seed's
    # torque turns right by θ; if that way is still shut the guard turns further right.
    ahead = nb(2, (9.0, 0.0))
    d = decide(me(), (40.0, 0.0), [ahead], P, 0.0)
    assert d.blocking
    assert d.direction_ne[1] > 0.0  # heading north, right is east
    assert d.speed_mps >= crowd.ACCEPT_SPEED_SHARE * P.max_speed_mps - 1e-9
    assert d.extra_turn_deg >= 0.0


def test_a_neighbour_moving_away_counts_its_own_braking() -> None:
    # Same gap; one neighbour flies away at 2 m/s, the other hovers: the one flying away
    # leaves more room (it needs its braking distance to stop or turn back).
    still = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (10.0, 0.0))], P, 100.0)
    going = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (10.0, 0.0), vel=(2.0, 0.0))], P, 100.0)
    extra = braking_distance_m(2.0, P.max_accel_mps2, P.jerk_mps3)
    assert going[0].allowed_m == pytest.approx(still[0].allowed_m + crowd.GAP_SHARE * extra)
    # Heard 1 s ago: it may have been braking since then, so its stop is counted from
    # where it was then (dead reckoning alone would put it 2 m further away).
    old = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (12.0, 0.0), vel=(2.0, 0.0), age=1.0)], P, 100.0)
    assert old[0].allowed_m == pytest.approx(going[0].allowed_m)


def test_old_information_and_poor_gps_widen_the_margin() -> None:
    fresh = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (12.0, 0.0))], P, 100.0)[0]
    old = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (12.0, 0.0), age=1.0)], P, 100.0)[0]
    poor = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (12.0, 0.0), hacc=3.0)], P, 100.0)[0]
    k = crowd.GPS_SIGMAS / math.sqrt(2.0)
    assert fresh.margin_m == pytest.approx(5.0 + k * math.hypot(1.0, 1.0))
    assert old.margin_m == pytest.approx(
        fresh.margin_m + 0.5 * P.max_accel_mps2 + crowd.VELOCITY_ERROR_MPS
    )
    assert poor.margin_m == pytest.approx(5.0 + k * math.hypot(1.0, 3.0))
    assert old.allowed_m < fresh.allowed_m and poor.allowed_m < fresh.allowed_m


def test_height_counts_a_landing_neighbour_below_is_no_obstacle() -> None:
    level = crowd.gaps((0.0, 0.0), -10.0, 1.0, [nb(2, (6.0, 0.0))], P, 100.0)
    below = NeighbourEstimate(**{**_fields(nb(2, (6.0, 0.0))), "down_m": -1.0})
    low = crowd.gaps((0.0, 0.0), -10.0, 1.0, [below], P, 100.0)
    assert level[0].allowed_m < 0.0
    assert low == [] or low[0].allowed_m > 0.0


def _fields(e: NeighbourEstimate) -> dict[str, object]:
    return {f: getattr(e, f) for f in e.__slots__}  # type: ignore[attr-defined]


def test_goal_conflict_gives_the_lower_id_the_right_of_way() -> None:
    # Goals 6 m apart: both cannot hover there at once. UAV 1 takes the larger share, and
    # UAV 2 also keeps clear of UAV 1's goal until UAV 1 has landed.
    g1, g2 = (20.0, 0.0), (20.0, 6.0)
    one = crowd.gaps((0.0, 0.0), None, 1.0, [nb(2, (0.0, 12.0), goal=g2)], P, 100.0, 1, g1)
    two = crowd.gaps((0.0, 12.0), None, 1.0, [nb(1, (0.0, 0.0), goal=g1)], P, 100.0, 2, g2)
    (a,) = one
    (b,) = (g for g in two if g.id == 1)
    assert a.allowed_m > b.allowed_m
    assert a.allowed_m + b.allowed_m == pytest.approx(12.0 - a.margin_m)
    assert any(g.id == -1 for g in two)  # the keep-out around UAV 1's goal
    landed = crowd.gaps(
        (0.0, 12.0), None, 1.0, [nb(1, (20.0, 0.0), goal=g1, state=6)], P, 100.0, 2, g2
    )
    assert not any(g.id == -1 for g in landed)


def test_flocking_uav_never_turns_against_its_flock_goal() -> None:
    ahead = nb(2, (8.0, 0.0), flock=2)
    d = decide(me(flock=1), (40.0, 0.0), [ahead], P, 0.0)
    assert d.direction_ne[0] >= -1e-12


# --- the property: the commanded speed always lets it stop inside its share ------------

coord = st.floats(-30.0, 30.0, allow_nan=False)
vel = st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))


@st.composite
def crowds(draw: st.DrawFn) -> tuple[OwnState, Vec2, list[NeighbourEstimate], BehaviourParams]:
    params = BehaviourParams(
        max_speed_mps=draw(st.floats(0.5, 3.0)),
        safety_distance_m=draw(st.floats(2.0, 6.0)),
        reaction_distance_m=draw(st.floats(3.0, 15.0)),
        gps_hacc_m=draw(st.floats(0.0, 2.0)),
    )
    own = OwnState(
        id=draw(st.integers(1, 50)),
        position_ne=(0.0, 0.0),
        velocity_ne=draw(vel),
        flock=draw(st.integers(0, 1)),
        gps_hacc_m=draw(st.floats(0.0, 2.0)),
    )
    goal = (draw(coord), draw(coord))
    nbs = [
        nb(
            100 + i,
            (draw(coord), draw(coord)),
            vel=draw(vel),
            hacc=draw(st.floats(0.0, 2.0)),
            age=draw(st.floats(0.0, 3.0)),
            flock=draw(st.integers(0, 2)),
            goal=draw(st.one_of(st.none(), st.tuples(coord, coord))),
        )
        for i in range(draw(st.integers(1, 10)))
    ]
    return own, goal, nbs, params


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowds())
def test_braking_distance_never_exceeds_the_free_gap(
    case: tuple[OwnState, Vec2, list[NeighbourEstimate], BehaviourParams],
) -> None:
    own, goal, nbs, params = case
    d = decide(own, goal, nbs, params, 0.0)
    assert 0.0 < d.speed_mps <= params.max_speed_mps or d.arrived
    others = [n for n in nbs if own.flock == 0 or n.flock != own.flock]
    hacc = own.gps_hacc_m if own.gps_hacc_m is not None else params.gps_hacc_m
    gs = crowd.gaps(own.position_ne, None, hacc, others, params, math.inf, own.id, goal)
    stop = braking_distance_m(d.speed_mps, params.max_accel_mps2, params.jerk_mps3)
    for g in gs:
        c = d.direction_ne[0] * g.ux + d.direction_ne[1] * g.uy
        if c <= 1e-6:
            continue
        free = max(g.allowed_m, 0.0)
        # The step never runs into a share of a gap...
        assert d.flight_step_m * c <= free + 1e-6
        # ...and the speed lets it stop inside it (the stop case sends the least speed
        # with the waypoint where it is: braking to hold).
        if d.speed_rule != "stop":
            assert c * (stop + d.speed_mps * crowd.LATENCY_S) <= free + 1e-6
        else:
            assert d.flight_step_m == 0.0
