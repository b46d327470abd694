"""The potential-field baseline (issue #15): it deadlocks in a head-on encounter, where the
force/torque planner's torque breaks the symmetry. Two point UAVs with perfect
information, flying exactly the commanded velocity, decide with the real planners."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.neighbours import NeighbourState, OwnState, Vec2, estimate
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planners import plan
from swarm_agent.core.planners.potential_field import decide_potential_field, gain


def _fly(
    planner: str, starts: list[Vec2], goals: list[Vec2], seconds: float = 120.0
) -> tuple[list[bool], float, list[float]]:
    """Fly point UAVs (velocity = command, 10 Hz, neighbours heard every tick). Returns
    who arrived, the closest approach and how far each moved (the diameter of its track)
    in the second half of the flight."""
    params = BehaviourParams(planner=planner, gps_hacc_m=0.0)
    pos = list(starts)
    vel: list[Vec2] = [(0.0, 0.0)] * len(pos)
    arrived = [False] * len(pos)
    closest = math.inf
    dt = params.planner_period_s
    late: list[list[Vec2]] = [[] for _ in pos]
    ticks = int(seconds / dt)
    for k in range(ticks):
        now = k * dt
        new_vel: list[Vec2] = []
        for i in range(len(pos)):
            if arrived[i]:
                new_vel.append((0.0, 0.0))
                continue
            me = OwnState(i + 1, pos[i], vel[i], gps_hacc_m=0.0)
            nbs = [
                estimate(
                    me,
                    NeighbourState(
                        j + 1, k, now, now, now, pos[j], -10.0, vel[j], (0.0, 0.0), None, 0, 0.0
                    ),
                    now,
                    params.comm_period_s,
                )
                for j in range(len(pos))
                if j != i
            ]
            d = plan(me, goals[i], nbs, params, now)
            if d.arrived:
                arrived[i] = True
                new_vel.append((0.0, 0.0))
                continue
            wx, wy = d.waypoint_ne[0] - pos[i][0], d.waypoint_ne[1] - pos[i][1]
            h = math.hypot(wx, wy)
            s = min(d.speed_mps, h / dt)
            new_vel.append((wx / h * s, wy / h * s) if h > 1e-9 else (0.0, 0.0))
        vel = new_vel
        pos = [(p[0] + v[0] * dt, p[1] + v[1] * dt) for p, v in zip(pos, vel, strict=True)]
        for i in range(len(pos)):
            if k >= ticks // 2:
                late[i].append(pos[i])
            for j in range(i + 1, len(pos)):
                closest = min(closest, math.dist(pos[i], pos[j]))
    moved = [max(math.dist(p, q) for p in track for q in track[::10]) for track in late]
    return arrived, closest, moved


HEAD_ON = ([(0.0, 0.0), (40.0, 0.0)], [(40.0, 0.0), (0.0, 0.0)])


def test_potential_field_deadlocks_head_on() -> None:
    arrived, closest, moved = _fly("potential-field", *HEAD_ON)
    assert arrived == [False, False]
    # For the last minute each hovers on the spot (to and fro, under 1 Hz-style estimates
    # 1 s ahead), facing the other: the field's local minimum.
    assert max(moved) < 5.0, moved
    assert closest > BehaviourParams().safety_distance_m  # safe, but stuck


def test_force_torque_passes_the_same_head_on() -> None:
    arrived, closest, _ = _fly("force-torque", *HEAD_ON)
    assert arrived == [True, True]
    assert closest > 0.0


def test_orca_passes_the_same_head_on() -> None:
    arrived, closest, _ = _fly("orca", *HEAD_ON)
    assert arrived == [True, True]
    assert closest >= BehaviourParams().safety_distance_m - 0.05


def test_repulsion_balances_attraction_at_the_equilibrium_distance() -> None:
    params = BehaviourParams(planner="potential-field")
    rho_eq = params.safety_distance_m + 0.25 * params.reaction_distance_m
    rho0 = params.safety_distance_m + params.reaction_distance_m
    assert gain(params) * (1 / rho_eq - 1 / rho0) / rho_eq**2 == pytest.approx(1.0)
    me = OwnState(1, (0.0, 0.0), (0.0, 0.0))
    nb_far = estimate(
        me,
        NeighbourState(
            2, 1, 0.0, 0.0, 0.0, (rho0 + 1, 0.0), -10.0, (0.0, 0.0), (0.0, 0.0), None, 0, 0.0
        ),
        0.0,
        1.0,
    )
    free = decide_potential_field(me, (40.0, 0.0), [nb_far], params, 0.0)
    assert free.risky == () and free.speed_mps == params.max_speed_mps
    nb_near = estimate(
        me,
        NeighbourState(
            2, 1, 0.0, 0.0, 0.0, (6.0, 0.0), -10.0, (0.0, 0.0), (0.0, 0.0), None, 0, 0.0
        ),
        0.0,
        1.0,
    )
    back = decide_potential_field(me, (40.0, 0.0), [nb_near], params, 0.0)
    assert back.direction_ne[0] < 0  # inside ρ*: pushed back, away from the goal
    assert [r.id for r in back.risky] == [2]
