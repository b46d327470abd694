"""The ORCA planner (issue #15): our linear programs against RVO2 (``pyrvo``) on random
cases, and the textbook answers — head-on and crossing pairs both yield, reciprocally."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState, Vec2
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planners import PLANNERS, plan
from swarm_agent.core.planners.orca import (
    SYMMETRY_NUDGE,
    Line,
    Other,
    decide_orca,
    linear_program2,
    orca_lines,
    orca_setup,
    orca_velocity,
)

pyrvo = pytest.importorskip("pyrvo")


def _f32(v: float) -> float:
    return float(np.float32(v))


def _f32v(v: Vec2) -> Vec2:
    return (_f32(v[0]), _f32(v[1]))


def _penetration(lines: list[Line], v: Vec2) -> float:
    """How far ``v`` lies outside the worst half-plane (≤ 0 inside all)."""
    return max(
        (ln.direction[0] * (ln.point[1] - v[1]) - ln.direction[1] * (ln.point[0] - v[0]))
        for ln in lines
    )


def _random_case(rng: random.Random) -> tuple[dict[str, object], list[Other]]:
    case: dict[str, object] = {
        "pos": _f32v((rng.uniform(-2, 2), rng.uniform(-2, 2))),
        "vel": _f32v((rng.uniform(-2, 2), rng.uniform(-2, 2))),
        "pref": _f32v((rng.uniform(-3, 3), rng.uniform(-3, 3))),
        "radius": _f32(rng.uniform(0.5, 4)),
        "vmax": _f32(rng.uniform(0.5, 3)),
        "tau": _f32(rng.uniform(1, 6)),
    }
    others = [
        Other(
            _f32v((rng.uniform(-20, 20), rng.uniform(-20, 20))),
            _f32v((rng.uniform(-3, 3), rng.uniform(-3, 3))),
            _f32(rng.uniform(0.5, 4)),
        )
        for _ in range(rng.randint(1, 12))
    ]
    return case, others


def test_orca_velocity_matches_rvo2_on_random_cases() -> None:
    rng = random.Random(15)
    dt = _f32(0.1)
    neighbour_dist = 30.0
    feasible = infeasible = 0
    for _ in range(1500):
        case, others = _random_case(rng)
        pos, vel, pref = case["pos"], case["vel"], case["pref"]
        r, vmax, tau = case["radius"], case["vmax"], case["tau"]
        assert isinstance(pos, tuple) and isinstance(vel, tuple) and isinstance(pref, tuple)
        assert isinstance(r, float) and isinstance(vmax, float) and isinstance(tau, float)
        sim = pyrvo.RVOSimulator()
        sim.set_time_step(dt)
        sim.add_agent(pos, neighbour_dist, 100, tau, tau, r, vmax, vel)
        sim.set_agent_pref_velocity(0, pref)
        for o in others:
            sim.add_agent(o.position, neighbour_dist, 100, tau, tau, o.radius, 3.0, o.velocity)
        sim.do_step()
        v = sim.get_agent_velocity(0)
        theirs = (v.x, v.y)

        # RVO2 takes the neighbours within neighbour_dist, closest first.
        def d2(o: Other, pos: Vec2 = pos) -> float:
            return (o.position[0] - pos[0]) ** 2 + (o.position[1] - pos[1]) ** 2

        near = sorted((o for o in others if d2(o) < neighbour_dist**2), key=d2)
        ours = orca_velocity(pos, vel, pref, vmax, r, near, tau, dt)
        lines = orca_lines(pos, vel, r, near, tau, dt)
        fail, _ = linear_program2(lines, vmax, pref)
        if fail == len(lines):
            feasible += 1
            assert math.dist(ours, theirs) < 1e-3, (case, others, ours, theirs)
        else:
            # Infeasible: the 3-D program minimises the worst penetration. RVO2 in float32
            # may step a little outside the max-speed disc; we stay in it, at the same
            # worst penetration within float32 noise.
            infeasible += 1
            assert math.hypot(*ours) <= vmax * (1 + 1e-9)
            assert _penetration(lines, ours) <= _penetration(lines, theirs) + 5e-3 * max(
                1.0, abs(_penetration(lines, theirs))
            ), (case, others, ours, theirs)
    assert feasible > 500 and infeasible > 50  # both programs were exercised


def _estimate(me: OwnState, other: OwnState, hacc: float = 0.0) -> NeighbourEstimate:
    """``other`` as ``me`` sees it with perfect information (dead-reckoned 1 s ahead)."""
    t = 1.0
    pje = (
        other.position_ne[0] + other.velocity_ne[0] * t,
        other.position_ne[1] + other.velocity_ne[1] * t,
    )
    pe = (me.position_ne[0] + me.velocity_ne[0] * t, me.position_ne[1] + me.velocity_ne[1] * t)
    d = (pe[0] - pje[0], pe[1] - pje[1])
    return NeighbourEstimate(
        id=other.id,
        flock=0,
        position_ne=other.position_ne,
        velocity_ne=other.velocity_ne,
        estimated_position_ne=pje,
        offset_ne=d,
        distance_m=math.hypot(*d),
        gps_hacc_m=hacc,
    )


PARAMS = BehaviourParams(planner="orca", gps_hacc_m=0.0)


def _new_velocity(me: OwnState, other: OwnState, goal: Vec2) -> Vec2:
    d = plan(me, goal, [_estimate(me, other)], PARAMS, 0.0)
    return (d.direction_ne[0] * d.speed_mps, d.direction_ne[1] * d.speed_mps)


def _collision_free(pa: Vec2, va: Vec2, pb: Vec2, vb: Vec2, radius: float, tau: float) -> bool:
    """The closest approach of the two within ``tau`` at these velocities is ≥ radius."""
    rp = (pb[0] - pa[0], pb[1] - pa[1])
    rv = (vb[0] - va[0], vb[1] - va[1])
    vv = rv[0] ** 2 + rv[1] ** 2
    t = 0.0 if vv == 0 else min(max(-(rp[0] * rv[0] + rp[1] * rv[1]) / vv, 0.0), tau)
    return math.hypot(rp[0] + rv[0] * t, rp[1] + rv[1] * t) >= radius - 1e-6


def test_head_on_pair_both_yield_reciprocally() -> None:
    a = OwnState(1, (0.0, 0.0), (2.0, 0.0), gps_hacc_m=0.0)
    b = OwnState(2, (20.0, 0.0), (-2.0, 0.0), gps_hacc_m=0.0)
    setup = orca_setup(PARAMS, 0.0)
    radius = 2 * setup.radius_m
    assert radius == PARAMS.safety_distance_m
    # On their current velocities they collide within the time horizon.
    assert not _collision_free(
        a.position_ne, a.velocity_ne, b.position_ne, b.velocity_ne, radius, setup.time_horizon_s
    )
    va = _new_velocity(a, b, (40.0, 0.0))
    vb = _new_velocity(b, a, (-20.0, 0.0))
    # Both yield sideways, by the same amount (point symmetry: vb = −va) ...
    assert abs(va[1]) > 0.3
    assert va == pytest.approx((-vb[0], -vb[1]), abs=1e-9)
    # ... which is to the same hand of each (both right or both left: no dance) ...
    cross_a = 2.0 * va[1] - 0.0 * va[0]  # own heading (1, 0) × new velocity
    cross_b = -2.0 * vb[1] - 0.0 * vb[0]  # own heading (−1, 0) × new velocity
    assert cross_a * cross_b > 0
    # ... and each takes half: together they leave the velocity obstacle, exactly.
    assert _collision_free(a.position_ne, va, b.position_ne, vb, radius, setup.time_horizon_s)
    both_half = _collision_free(
        a.position_ne,
        (0.5 * (va[0] + 2.0), 0.5 * va[1]),
        b.position_ne,
        (0.5 * (vb[0] - 2.0), 0.5 * vb[1]),
        radius,
        setup.time_horizon_s,
    )
    assert not both_half  # half of each change alone is not enough: the work is shared
    # They keep most of their speed along the way: ORCA changes the velocity minimally.
    assert va[0] > 1.0


def test_crossing_pair_both_yield_reciprocally() -> None:
    a = OwnState(1, (-12.0, 0.0), (2.0, 0.0), gps_hacc_m=0.0)  # flies north
    b = OwnState(2, (0.0, -12.0), (0.0, 2.0), gps_hacc_m=0.0)  # flies east
    setup = orca_setup(PARAMS, 0.0)
    radius = 2 * setup.radius_m
    assert not _collision_free(
        a.position_ne, a.velocity_ne, b.position_ne, b.velocity_ne, radius, setup.time_horizon_s
    )
    va = _new_velocity(a, b, (30.0, 0.0))
    vb = _new_velocity(b, a, (0.0, 30.0))
    # Mirror images across the diagonal north = east: the same share of the work each
    # (up to the lean to the right, SYMMETRY_NUDGE, which a mirror turns into a left one).
    assert va == pytest.approx((vb[1], vb[0]), abs=2 * SYMMETRY_NUDGE * PARAMS.max_speed_mps + 1e-9)
    assert math.dist(va, a.velocity_ne) > 0.1 and math.dist(vb, b.velocity_ne) > 0.1
    assert _collision_free(a.position_ne, va, b.position_ne, vb, radius, setup.time_horizon_s)


def test_alone_orca_flies_straight_to_the_goal_at_full_speed() -> None:
    me = OwnState(1, (0.0, 0.0), (0.0, 0.0))
    d = decide_orca(me, (30.0, 40.0), [], PARAMS, 3.0)
    assert d.speed_mps == PARAMS.max_speed_mps
    assert d.direction_ne == pytest.approx((0.6, 0.8))
    assert d.time_s == 3.0 and not d.arrived
    near = decide_orca(me, (0.5, 0.0), [], PARAMS, 3.0)
    assert near.waypoint_ne == (0.5, 0.0) and near.arrived


def test_gps_accuracy_of_both_widens_the_orca_radius() -> None:
    a = OwnState(1, (0.0, 0.0), (2.0, 0.0), gps_hacc_m=0.0)
    b = OwnState(2, (0.0, 9.0), (2.0, 0.0), gps_hacc_m=0.0)  # abreast, 9 m to the east
    goal = (40.0, 0.0)
    exact = plan(a, goal, [_estimate(a, b, hacc=0.0)], PARAMS, 0.0)
    assert exact.direction_ne == pytest.approx((1.0, 0.0))  # 9 m > 5 m: nothing to do
    own_noisy = OwnState(1, (0.0, 0.0), (2.0, 0.0), gps_hacc_m=1.5)
    noisy = plan(own_noisy, goal, [_estimate(a, b, hacc=1.5)], PARAMS, 0.0)
    # 5 + 2·1.5 + 2·1.5 = 11 m > 9 m: in collision, it moves away (west).
    assert noisy.direction_ne[1] < -0.1


def test_registry_names_every_planner() -> None:
    assert set(PLANNERS) == {"force-torque", "orca", "potential-field"}
    with pytest.raises(ValueError, match=r"planner: must be one of 'force-torque', 'orca'"):
        BehaviourParams(planner="rvo")
