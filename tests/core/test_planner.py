"""Tests for the planner: collision avoidance (SPEC §3), flocking and the combination (§5)."""

from __future__ import annotations

import json
import math

import pytest

from swarm_agent.core.distances import flight_step_m
from swarm_agent.core.neighbours import NeighbourEstimate, NeighbourState, OwnState, estimate
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import REFLECTED_SPEED_FLOOR, decide, risk
from swarm_agent.core.vec import Vec2, cos_sim, dot, norm, rot_right, unit

P = BehaviourParams()  # safety 5, reaction 10, max speed 2, flock range 5 → desired 7, max 12
NORTH: Vec2 = (1.0, 0.0)


def nb(
    id: int,
    pos: Vec2,
    me: Vec2,
    *,
    vel: Vec2 = (0.0, 0.0),
    flock: int = 0,
    est: Vec2 | None = None,
) -> NeighbourEstimate:
    """An estimate with no dead reckoning on my side: d^e = me − est."""
    e = pos if est is None else est
    off = (me[0] - e[0], me[1] - e[1])
    return NeighbourEstimate(
        id=id,
        flock=flock,
        position_ne=pos,
        velocity_ne=vel,
        estimated_position_ne=e,
        offset_ne=off,
        distance_m=math.hypot(*off),
    )


def own(pos: Vec2 = (0.0, 0.0), vel: Vec2 = (0.0, 0.0), flock: int = 0, id: int = 1) -> OwnState:
    return OwnState(id=id, position_ne=pos, velocity_ne=vel, flock=flock)


# --- collision avoidance ---------------------------------------------------------------


def test_no_neighbours_flies_straight_to_the_goal_at_max_speed() -> None:
    d = decide(own(), (40.0, 0.0), [], P, 3.5)
    assert d.time_s == 3.5
    assert d.direction_ne == NORTH
    assert d.speed_mps == P.max_speed_mps
    assert d.flight_step_m == pytest.approx(flight_step_m(P))
    assert d.waypoint_ne == pytest.approx((flight_step_m(P), 0.0))
    assert d.risky == () and not d.blocking and d.closest_risky_id is None
    assert d.f_anti_ne == (0.0, 0.0)
    assert d.goal_distance_m == 40.0 and not d.arrived
    assert d.in_street is None and not d.flocking


def test_head_on_both_turn_right_and_pass_on_opposite_sides() -> None:
    # Hovering 4 m apart (closing at speed they would brake first: tests/core/test_crowd.py).
    a, b = own((0.0, 0.0), (0.0, 0.0), id=1), own((4.0, 0.0), (0.0, 0.0), id=2)
    da = decide(a, (40.0, 0.0), [nb(2, b.position_ne, a.position_ne, vel=b.velocity_ne)], P, 0)
    db = decide(b, (-36.0, 0.0), [nb(1, a.position_ne, b.position_ne, vel=a.velocity_ne)], P, 0)
    for d in (da, db):
        assert d.blocking
        assert d.theta_deg == pytest.approx(90.0)  # full risk: inside the safety distance
        assert d.risky[0].risk == 1.0
    assert da.direction_ne == pytest.approx((0.0, 1.0))  # heading north, right is east
    assert db.direction_ne == pytest.approx((0.0, -1.0))  # heading south, right is west
    # Turning right means clockwise: the turn is to the right of each one's goal direction.
    assert rot_right(da.f_goal_ne, math.pi / 2) == pytest.approx(da.direction_ne)
    assert rot_right(db.f_goal_ne, math.pi / 2) == pytest.approx(db.direction_ne)
    assert da.waypoint_ne[1] > 0.0 > db.waypoint_ne[1]


def test_head_on_partial_risk_turns_by_theta() -> None:
    # Distance 10: x = 0.5, risk 0.75, θ = 67.5°.
    d = decide(own(), (40.0, 0.0), [nb(2, (10.0, 0.0), (0.0, 0.0))], P, 0)
    assert d.blocking
    assert d.risky[0].risk == pytest.approx(0.75)
    assert d.theta_deg == pytest.approx(67.5)
    t = math.radians(67.5)
    assert d.direction_ne == pytest.approx((math.cos(t), math.sin(t)))
    assert d.f_anti_ne == d.direction_ne


def _neighbour_at_similarity(s: float, distance: float = 8.0) -> NeighbourEstimate:
    # d^e (neighbour → me) at cosine s with the goal direction north.
    u = (s, math.sqrt(1.0 - s * s))
    return nb(2, (-u[0] * distance, -u[1] * distance), (0.0, 0.0))


def test_blocking_boundary_repulsion_branch() -> None:
    n = _neighbour_at_similarity(-0.69)
    d = decide(own(), (40.0, 0.0), [n], P, 0)
    assert cos_sim(d.f_rep_ne, d.f_goal_ne) == pytest.approx(-0.69)
    assert not d.blocking
    assert d.theta_deg == 0.0
    r = risk(8.0, 5.0, 10.0)
    f_rep = (-0.69 * r, math.sqrt(1 - 0.69**2) * r)
    assert d.f_rep_ne == pytest.approx(f_rep)
    assert d.f_anti_ne == pytest.approx(f_rep)
    assert d.direction_ne == pytest.approx(unit((f_rep[0] + 1.0, f_rep[1])))


def test_blocking_boundary_torque_branch() -> None:
    n = _neighbour_at_similarity(-0.71)
    d = decide(own(), (40.0, 0.0), [n], P, 0)
    assert d.blocking
    r = risk(8.0, 5.0, 10.0)
    assert d.theta_deg == pytest.approx(90.0 * r)
    assert d.direction_ne == pytest.approx(rot_right(NORTH, math.radians(90.0 * r)))


@pytest.mark.parametrize(
    ("distance", "expected"),
    [(5.0, 1.0), (10.0, 0.75), (15.0 - 1e-12, 0.0), (3.0, 1.0), (0.0, 1.0), (20.0, 0.0)],
)
def test_risk_values_and_clipping(distance: float, expected: float) -> None:
    assert risk(distance, 5.0, 10.0) == pytest.approx(expected, abs=1e-9)


def test_risk_reported_for_each_risky_neighbour() -> None:
    me = (0.0, 0.0)
    nbs = [nb(2, (5.0, 0.0), me), nb(3, (0.0, 10.0), me), nb(4, (-14.0, 0.0), me, vel=(1, 0))]
    d = decide(own(), (40.0, 0.0), nbs, P, 0)
    assert [r.id for r in d.risky] == [2, 3, 4]
    assert [r.risk for r in d.risky] == pytest.approx([1.0, 0.75, 1.0 - 0.9**2])
    assert d.closest_risky_id == 2


def test_neighbours_outside_the_avoidance_radius_are_ignored() -> None:
    d = decide(own(), (40.0, 0.0), [nb(2, (15.0, 0.0), (0.0, 0.0))], P, 0)
    assert d.risky == ()
    assert d.direction_ne == NORTH


def test_exclusion_flying_away_and_not_on_my_way() -> None:
    me = (0.0, 0.0)
    # Behind me (goal is north), flying away south.
    away_behind = nb(2, (-6.0, 0.0), me, vel=(-2.0, 0.0))
    d = decide(own(me, (2.0, 0.0)), (40.0, 0.0), [away_behind], P, 0)
    assert d.risky == ()
    # Behind me but closing in: risky.
    closing = nb(2, (-6.0, 0.0), me, vel=(3.0, 0.0))
    d = decide(own(me, (2.0, 0.0)), (40.0, 0.0), [closing], P, 0)
    assert [r.id for r in d.risky] == [2]


def test_exclusion_does_not_apply_to_a_neighbour_on_my_way() -> None:
    me = (0.0, 0.0)
    # Ahead of me and flying away (faster, north): still on my way → risky.
    ahead = nb(2, (6.0, 0.0), me, vel=(3.0, 0.0))
    d = decide(own(me, (2.0, 0.0)), (40.0, 0.0), [ahead], P, 0)
    assert [r.id for r in d.risky] == [2]


def test_exclusion_uses_current_positions_not_estimates() -> None:
    me = (0.0, 0.0)
    # Now behind me and flying away, but its estimate is (wrongly) ahead: excluded anyway.
    n = nb(2, (-6.0, 0.0), me, vel=(-2.0, 0.0), est=(6.0, 0.0))
    assert decide(own(me, (2.0, 0.0)), (40.0, 0.0), [n], P, 0).risky == ()


def test_distance_rules_use_the_estimate() -> None:
    me = (0.0, 0.0)
    # Now 20 m away (outside), but at its next message 8 m away: risky at the estimate.
    n = nb(2, (20.0, 0.0), me, vel=(-12.0, 0.0), est=(8.0, 0.0))
    d = decide(own(me), (40.0, 0.0), [n], P, 0)
    assert d.risky[0].distance_m == pytest.approx(8.0)
    assert d.risky[0].risk == pytest.approx(risk(8.0, 5.0, 10.0))


def test_flock_groups_decide_who_is_risky() -> None:
    me = (0.0, 0.0)
    same = nb(2, (6.0, 0.0), me, flock=1)
    other = nb(3, (6.0, 1.0), me, flock=2)
    alone = nb(4, (6.0, -1.0), me, flock=0)
    # Flying alone: every neighbour is a candidate, even one with a non-zero group.
    d = decide(own(me, flock=0), (40.0, 0.0), [same, other, alone], P, 0)
    assert [r.id for r in d.risky] == [2, 3, 4]
    # In flock 1: the member is not risky, the others are.
    d = decide(own(me, flock=1), (40.0, 0.0), [same, other, alone], P, 0)
    assert [r.id for r in d.risky] == [3, 4]
    assert d.member_ids == (2,)


def test_no_goal_left_waypoint_is_the_goal() -> None:
    g = (12.5, -3.0)
    d = decide(own(g), g, [nb(2, (14.0, -3.0), g)], P, 0)
    assert d.waypoint_ne == g
    assert d.flight_step_m == 0.0
    assert d.arrived


def test_goal_closer_than_the_flight_step() -> None:
    d = decide(own(), (0.5, 0.0), [], P, 0)
    assert d.flight_step_m == 0.5
    assert d.waypoint_ne == (0.5, 0.0)
    assert d.arrived  # within goal_tolerance_m = 1


def test_nothing_flies_past_the_goal_while_avoiding() -> None:
    goal = (1.5, 0.0)
    d = decide(own(), goal, [nb(2, (-7.0, 1.0), (0.0, 0.0), vel=(2.0, 0.0))], P, 0)
    assert d.risky
    assert d.flight_step_m <= 1.5
    assert dot(d.waypoint_ne, d.f_goal_ne) <= 1.5 + 1e-12


def test_arrival_alone_uses_goal_tolerance() -> None:
    assert decide(own((39.2, 0.0)), (40.0, 0.0), [], P, 0).arrived
    assert not decide(own((38.5, 0.0)), (40.0, 0.0), [], P, 0).arrived


def test_arrival_in_a_flock_uses_the_max_flock_distance() -> None:
    p = P.replace(goal_tolerance_m=0.5)
    assert decide(own((29.0, 0.0), flock=3), (40.0, 0.0), [], p, 0).arrived  # 11 ≤ 12
    assert not decide(own((27.0, 0.0), flock=3), (40.0, 0.0), [], p, 0).arrived  # 13 > 12


def test_bad_inputs_are_named() -> None:
    with pytest.raises(ValueError, match=r"own\.position_ne"):
        decide(own((math.nan, 0.0)), (1.0, 0.0), [], P, 0)
    with pytest.raises(ValueError, match="goal_ne"):
        decide(own(), (math.inf, 0.0), [], P, 0)
    bad = nb(7, (3.0, 3.0), (0.0, 0.0), flock=1, est=(math.nan, 0.0))
    with pytest.raises(ValueError, match="member 7"):
        decide(own(flock=1), (40.0, 0.0), [bad], P, 0)


def test_to_log_dict_is_json() -> None:
    me = (0.0, 0.0)
    d = decide(
        own(me, flock=1),
        (40.0, 0.0),
        [nb(2, (6.0, 0.0), me), nb(3, (3.0, 3.0), me, flock=1)],
        P,
        1.25,
    )
    out = json.loads(json.dumps(d.to_log_dict()))
    assert out["time_s"] == 1.25
    assert out["risky"] == [{"id": 2, "distance_m": 6.0, "risk": pytest.approx(0.99)}]
    assert out["member_ids"] == [3]
    assert out["in_street"] is True
    for key in (
        "waypoint_ne",
        "direction_ne",
        "f_rep_ne",
        "f_goal_ne",
        "f_anti_ne",
        "f_members_ne",
        "f_flock_goal_ne",
    ):
        assert len(out[key]) == 2
    for key in ("speed_mps", "flight_step_m", "goal_distance_m", "blocking", "reflected"):
        assert key in out


# --- flocking --------------------------------------------------------------------------


def test_member_force_signs() -> None:
    me = (0.0, 0.0)
    goal = (100.0, 0.0)
    # Too far (x = 0.5): attraction towards it, magnitude 0.25.
    d = decide(own(me, flock=1), goal, [nb(2, (0.0, 9.5), me, flock=1)], P, 0)
    assert d.f_members_ne == pytest.approx((0.0, 0.25))
    # Too close (x = −0.8): repulsion, magnitude 0.64.
    d = decide(own(me, flock=1), goal, [nb(2, (0.0, 3.0), me, flock=1)], P, 0)
    assert d.f_members_ne == pytest.approx((0.0, -0.64))
    # At the desired distance: nothing.
    d = decide(own(me, flock=1), goal, [nb(2, (0.0, 7.0), me, flock=1)], P, 0)
    assert d.f_members_ne == pytest.approx((0.0, 0.0))
    # Far beyond the range: clipped at 1.
    d = decide(own(me, flock=1), goal, [nb(2, (0.0, 40.0), me, flock=1)], P, 0)
    assert d.f_members_ne == pytest.approx((0.0, 1.0))


def test_members_force_magnitude_of_the_largest_direction_of_the_sum() -> None:
    me = (0.0, 0.0)
    m1 = nb(2, (0.0, 9.5), me, flock=1)  # (0, +0.25)
    m2 = nb(3, (3.0, 0.0), me, flock=1)  # too close north: (−0.64, 0)
    d = decide(own(me, flock=1), (100.0, 0.0), [m1, m2], P, 0)
    expected_dir = unit((-0.64, 0.25))
    assert norm(d.f_members_ne) == pytest.approx(0.64)
    assert unit(d.f_members_ne) == pytest.approx(expected_dir)


def test_combination_weights_the_flock_goal() -> None:
    me = (0.0, 0.0)
    m = nb(2, (0.0, 9.5), me, flock=1)  # F_members = (0, 0.25)
    d = decide(own(me, flock=1), (100.0, 0.0), [m], P, 0)
    assert d.in_street
    fg = d.f_flock_goal_ne
    expected = unit((0.75 * fg[0], 0.25 + 0.75 * fg[1]))
    assert d.direction_ne == pytest.approx(expected)
    assert not d.reflected and d.speed_mps == P.max_speed_mps


def test_virtual_street_inside() -> None:
    me = (0.0, 0.0)
    m = nb(2, (0.0, 2.0), me, flock=1)
    d = decide(own(me, flock=1), (100.0, 0.0), [m], P, 0)
    # axis = (100, 0) + (100, −2); d_axis ≈ 1 m → inside a 10 m street.
    assert d.in_street is True
    assert d.f_flock_goal_ne == pytest.approx(unit((200.0, -2.0)))


def test_virtual_street_outside() -> None:
    me = (0.0, 0.0)
    m = nb(2, (0.0, 60.0), me, flock=1)
    d = decide(own(me, flock=1), (100.0, 0.0), [m], P, 0)
    # axis = (200, −60): d_axis = 100·60/‖axis‖ ≈ 28.7 m, 2·d_axis > 10.
    assert d.in_street is False
    assert d.f_flock_goal_ne == pytest.approx(NORTH)
    wide = P.replace(street_width_m=60.0)
    assert decide(own(me, flock=1), (100.0, 0.0), [m], wide, 0).in_street is True


def test_reflection_when_pointing_backwards() -> None:
    me = (0.0, 0.0)
    a = math.radians(135.0)
    q = (17.0 * math.cos(a), 17.0 * math.sin(a))  # far behind-right: x = 1, full attraction
    d = decide(own(me, flock=1), (100.0, 0.0), [nb(2, q, me, flock=1)], P, 0)
    assert d.in_street is False  # so F_flock_goal = F_goal = north
    assert d.f_members_ne == pytest.approx(unit(q))
    # n = (−√½, √½) points backwards: reflected to (√½, √½), speed 2·(1 − ½).
    assert d.reflected
    h = math.sqrt(0.5)
    assert d.direction_ne == pytest.approx((h, h))
    assert d.speed_mps == pytest.approx(P.max_speed_mps * (1.0 - 0.5))


def test_reflection_exactly_backwards_creeps_at_the_floor_speed() -> None:
    # The formula max·(1 − ‖proj‖²) gives 0 here; REFLECTED_SPEED_FLOOR keeps a crawl
    # so that a flock strung out in a line cannot deadlock (tests/core/test_planner_deadlocks).
    me = (0.0, 0.0)
    d = decide(own(me, flock=1), (100.0, 0.0), [nb(2, (-19.0, 0.0), me, flock=1)], P, 0)
    assert d.reflected
    assert d.direction_ne == pytest.approx(NORTH)
    assert d.speed_mps == pytest.approx(REFLECTED_SPEED_FLOOR * P.max_speed_mps, abs=1e-12)


def test_flocking_without_members_still_avoids() -> None:
    me = (0.0, 0.0)
    d = decide(own(me, flock=1), (40.0, 0.0), [nb(2, (4.0, 0.0), me, flock=2)], P, 0)
    assert d.blocking and d.in_street is True
    assert d.f_members_ne == (0.0, 0.0)
    assert d.direction_ne == pytest.approx((0.0, 1.0))  # F_m' = F_anti, weight of goal 0


def test_member_flight_step() -> None:
    me = (0.0, 0.0)
    # A member straight ahead at 8 m, desired 7: it may only be approached by 1 m.
    m = nb(2, (8.0, 0.0), me, flock=1)
    d = decide(own(me, flock=1), (100.0, 0.0), [m], P, 0)
    c = dot(d.direction_ne, (1.0, 0.0))
    assert c > 0
    assert d.flight_step_m == pytest.approx((8.0 - 7.0) / c)
    assert d.flight_step_m < flight_step_m(P)


def test_smallest_flight_step_wins() -> None:
    me = (0.0, 0.0)
    far = nb(2, (7.5, 3.0), me, flock=1)
    near = nb(3, (7.2, -1.0), me, flock=1)
    d = decide(own(me, flock=1), (100.0, 0.0), [far, near], P, 0)
    steps = []
    for m in (far, near):
        u = unit((-m.offset_ne[0], -m.offset_ne[1]))
        c = dot(d.direction_ne, u)
        if c > 0:
            steps.append(max(0.0, (m.distance_m - 7.0) / c))
    assert d.flight_step_m == pytest.approx(min([*steps, flight_step_m(P), 100.0]))
    # The goal distance wins when it is the smallest.
    d = decide(own(me, flock=1), (0.1, 0.0), [], P, 0)
    assert d.flight_step_m == pytest.approx(0.1)
    # A member dead ahead closer than desired: step 0 straight on, so the UAV slides past
    # it on its right (SLIDE_STEP_SHARE), along the tangent: no closer to it.
    d = decide(own(me, flock=1), (100.0, 0.0), [nb(4, (6.0, 0.0), me, flock=1)], P, 0)
    assert d.slid
    assert d.direction_ne == pytest.approx((0.0, 1.0))
    assert d.flight_step_m == pytest.approx(flight_step_m(P))


def test_members_behind_do_not_limit_the_step() -> None:
    me = (0.0, 0.0)
    d = decide(own(me, flock=1), (100.0, 0.0), [nb(2, (-7.0, 0.0), me, flock=1)], P, 0)
    assert d.flight_step_m == pytest.approx(flight_step_m(P))


# --- closed loop -----------------------------------------------------------------------


def test_closed_loop_head_on_pass_right_beyond_safety() -> None:
    """Two UAVs 40 m apart fly to each other's start; first-order kinematics, 10 Hz planner."""
    params = BehaviourParams(max_speed_mps=2.0, reaction_distance_m=10.0, safety_distance_m=5.0)
    pos = {1: (0.0, 0.0), 2: (40.0, 0.0)}
    vel: dict[int, Vec2] = {1: (0.0, 0.0), 2: (0.0, 0.0)}
    goal = {1: (40.0, 0.0), 2: (0.0, 0.0)}
    table: dict[int, NeighbourState] = {}
    dt = 0.1
    min_dist = math.inf
    east_max_1 = east_min_2 = 0.0
    done = False
    for k in range(int(60 / dt)):
        t = k * dt
        for i, phase in ((1, 0), (2, 5)):  # each broadcasts once a second, out of phase
            if k % 10 == phase:
                table[i] = NeighbourState(
                    id=i,
                    message_id=k,
                    received_s=t,
                    sender_timestamp_s=t,
                    position_time_s=t,
                    position_ne=pos[i],
                    down_m=-10.0,
                    velocity_ne=vel[i],
                    accel_ne=(0.0, 0.0),
                    goal_ne=goal[i],
                    flock=0,
                    gps_hacc_m=1.0,
                )
        decisions = {}
        for i in (1, 2):
            me = OwnState(id=i, position_ne=pos[i], velocity_ne=vel[i])
            j = 3 - i
            nbs = [estimate(me, table[j], t, params.comm_period_s)] if j in table else []
            decisions[i] = decide(me, goal[i], nbs, params, t)
        for i in (1, 2):
            wp = decisions[i].waypoint_ne
            dx, dy = wp[0] - pos[i][0], wp[1] - pos[i][1]
            length = math.hypot(dx, dy)
            s = min(decisions[i].speed_mps, length / dt)
            vel[i] = (dx / length * s, dy / length * s) if length > 1e-12 else (0.0, 0.0)
            pos[i] = (pos[i][0] + vel[i][0] * dt, pos[i][1] + vel[i][1] * dt)
        min_dist = min(min_dist, math.dist(pos[1], pos[2]))
        east_max_1 = max(east_max_1, pos[1][1])
        east_min_2 = min(east_min_2, pos[2][1])
        if decisions[1].arrived and decisions[2].arrived:
            done = True
            break
    assert done, "both UAVs should reach their goals"
    assert min_dist > params.safety_distance_m
    assert east_max_1 > 1.0  # UAV 1 heads north: its right is east
    assert east_min_2 < -1.0  # UAV 2 heads south: its right is west
