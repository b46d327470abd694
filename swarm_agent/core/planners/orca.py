"""ORCA, optimal reciprocal collision avoidance (van den Berg et al. 2011), as a planner.

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from swarm_agent.core.distances import flight_step_m
from swarm_agent.core.neighbours import NeighbourEstimate, OwnState, Vec2
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import (
    Decision,
    RiskyNeighbour,
    check_inputs,
    risk,
    straight_to_goal,
)
from swarm_agent.core.vec import EPS, ZERO, unit

__all__ = [
    "MAX_NEIGHBOURS",
    "MIN_SPEED_MPS",
    "RVO_EPSILON",
    "SYMMETRY_NUDGE",
    "Line",
    "OrcaSetup",
    "decide_orca",
    "linear_program2",
    "linear_program3",
    "orca_lines",
    "orca_setup",
    "orca_velocity",
]

#: At most this many neighbours, the closest, give a half-plane (RVO2's maxNeighbors).
MAX_NEIGHBOURS = 10

#: RVO2's tolerance for (almost) parallel lines.
RVO_EPSILON = 1e-5

#: Share of max speed by which the preferred velocity leans right of the goal when there
#: are neighbours. In an exactly symmetric head-on ORCA's answer is along the line of
#: centres (the cut-off circle's projection): both brake and stop facing each other, for
#: ever (ideal information, point UAVs: tests/core/test_planners_potential_field.py).
#: RVO2's own examples perturb the preferred velocity at random for this; a fixed lean to
#: the right is the deterministic form of it, and the same hand for everybody.
SYMMETRY_NUDGE = 0.01

#: The offboard setpoint's speed must be > 0: below this the UAV holds where it is.
MIN_SPEED_MPS = 0.05


class Line(NamedTuple):
    """An ORCA half-plane: the allowed velocities lie left of ``direction`` through ``point``
    (RVO2's convention, det(direction, point − v) ≤ 0)."""

    point: Vec2
    direction: Vec2


class Other(NamedTuple):
    """A neighbour as ORCA sees it."""

    position: Vec2
    velocity: Vec2
    radius: float


class OrcaSetup(NamedTuple):
    """The ORCA parameters derived from the behaviour keys (module docstring)."""

    radius_m: float
    """Own radius: half the safety distance plus own GPS 2σ."""
    time_horizon_s: float
    neighbour_distance_m: float
    time_step_s: float


def _det(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def orca_setup(params: BehaviourParams, own_hacc_m: float) -> OrcaSetup:
    """The radius, time horizon, neighbour distance and time step for these params."""
    ds = params.safety_distance_m
    dr = params.reaction_distance_m
    return OrcaSetup(
        radius_m=0.5 * ds + 2.0 * own_hacc_m,
        time_horizon_s=dr / params.max_speed_mps,
        neighbour_distance_m=ds + 2.0 * dr + 4.0 * own_hacc_m,
        time_step_s=params.planner_period_s,
    )


def orca_lines(
    position: Vec2,
    velocity: Vec2,
    radius: float,
    others: Sequence[Other],
    time_horizon_s: float,
    time_step_s: float,
) -> list[Line]:
    """One ORCA half-plane per other agent, in the order given (RVO2's construction)."""
    px, py = position
    vx, vy = velocity
    inv_th = 1.0 / time_horizon_s
    lines: list[Line] = []
    for o in others:
        rpx = o.position[0] - px
        rpy = o.position[1] - py
        rvx = vx - o.velocity[0]
        rvy = vy - o.velocity[1]
        dist_sq = rpx * rpx + rpy * rpy
        r = radius + o.radius
        r_sq = r * r
        if dist_sq > r_sq:
            # No collision: the velocity obstacle truncated at the time horizon.
            wx = rvx - inv_th * rpx
            wy = rvy - inv_th * rpy
            w_sq = wx * wx + wy * wy
            dot1 = wx * rpx + wy * rpy
            if dot1 < 0.0 and dot1 * dot1 > r_sq * w_sq:
                # Project on the cut-off circle.
                wl = math.sqrt(w_sq)
                uwx, uwy = wx / wl, wy / wl
                dx, dy = uwy, -uwx
                k = r * inv_th - wl
                ux, uy = k * uwx, k * uwy
            else:
                # Project on a leg.
                leg = math.sqrt(dist_sq - r_sq)
                if _det(rpx, rpy, wx, wy) > 0.0:
                    dx = (rpx * leg - rpy * r) / dist_sq
                    dy = (rpx * r + rpy * leg) / dist_sq
                else:
                    dx = -(rpx * leg + rpy * r) / dist_sq
                    dy = -(-rpx * r + rpy * leg) / dist_sq
                k = rvx * dx + rvy * dy
                ux, uy = k * dx - rvx, k * dy - rvy
        else:
            # Collision: project on the cut-off circle of one time step.
            inv_ts = 1.0 / time_step_s
            wx = rvx - inv_ts * rpx
            wy = rvy - inv_ts * rpy
            wl = math.hypot(wx, wy)
            if wl < EPS:
                # RVO2 divides by zero here (the other is exactly one time step of relative
                # motion away). Push straight away from it (or north when on top of it).
                h = math.sqrt(dist_sq)
                wx, wy = (-rpx / h, -rpy / h) if h > EPS else (1.0, 0.0)
                wl = 1.0
            uwx, uwy = wx / wl, wy / wl
            dx, dy = uwy, -uwx
            k = r * inv_ts - wl
            ux, uy = k * uwx, k * uwy
        lines.append(Line((vx + 0.5 * ux, vy + 0.5 * uy), (dx, dy)))
    return lines


def _linear_program1(
    lines: Sequence[Line], line_no: int, radius: float, opt: Vec2, direction_opt: bool
) -> Vec2 | None:
    (lpx, lpy), (ldx, ldy) = lines[line_no]
    dot = lpx * ldx + lpy * ldy
    disc = dot * dot + radius * radius - (lpx * lpx + lpy * lpy)
    if disc < 0.0:
        return None  # the max-speed disc lies wholly outside this line's half-plane
    sq = math.sqrt(disc)
    t_left = -dot - sq
    t_right = -dot + sq
    for i in range(line_no):
        (ipx, ipy), (idx, idy) = lines[i]
        denominator = _det(ldx, ldy, idx, idy)
        numerator = _det(idx, idy, lpx - ipx, lpy - ipy)
        if abs(denominator) <= RVO_EPSILON:
            if numerator < 0.0:
                return None  # parallel and on the wrong side
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if opt[0] * ldx + opt[1] * ldy > 0.0 else t_left
    else:
        t = ldx * (opt[0] - lpx) + ldy * (opt[1] - lpy)
        t = t_left if t < t_left else t_right if t > t_right else t
    return (lpx + t * ldx, lpy + t * ldy)


def linear_program2(
    lines: Sequence[Line], radius: float, opt: Vec2, direction_opt: bool = False
) -> tuple[int, Vec2]:
    """RVO2's linearProgram2: the velocity in the disc of ``radius`` closest to ``opt`` (or
    furthest along it, ``direction_opt``) that satisfies every line. Returns the index of
    the first line that made it infeasible (``len(lines)`` when feasible) and the result."""
    if direction_opt:
        result = (opt[0] * radius, opt[1] * radius)
    elif opt[0] * opt[0] + opt[1] * opt[1] > radius * radius:
        u = unit(opt)
        result = (u[0] * radius, u[1] * radius)
    else:
        result = opt
    for i, ((px, py), (dx, dy)) in enumerate(lines):
        if _det(dx, dy, px - result[0], py - result[1]) > 0.0:
            new = _linear_program1(lines, i, radius, opt, direction_opt)
            if new is None:
                return i, result
            result = new
    return len(lines), result


def linear_program3(lines: Sequence[Line], begin: int, radius: float, result: Vec2) -> Vec2:
    """RVO2's linearProgram3 (no obstacle lines): when the program is infeasible from line
    ``begin`` on, the velocity that minimises the largest penetration of any half-plane."""
    distance = 0.0
    for i in range(begin, len(lines)):
        (ipx, ipy), (idx, idy) = lines[i]
        if _det(idx, idy, ipx - result[0], ipy - result[1]) > distance:
            proj: list[Line] = []
            for j in range(i):
                (jpx, jpy), (jdx, jdy) = lines[j]
                determinant = _det(idx, idy, jdx, jdy)
                if abs(determinant) <= RVO_EPSILON:
                    if idx * jdx + idy * jdy > 0.0:
                        continue  # parallel, same direction
                    point = (0.5 * (ipx + jpx), 0.5 * (ipy + jpy))
                else:
                    k = _det(jdx, jdy, ipx - jpx, ipy - jpy) / determinant
                    point = (ipx + k * idx, ipy + k * idy)
                proj.append(Line(point, unit((jdx - idx, jdy - idy))))
            fail, new = linear_program2(proj, radius, (-idy, idx), True)
            if fail >= len(proj):
                result = new
            # else: floating-point trouble; RVO2 keeps the current result too.
            distance = _det(idx, idy, ipx - result[0], ipy - result[1])
    return result


def orca_velocity(
    position: Vec2,
    velocity: Vec2,
    preferred: Vec2,
    max_speed: float,
    radius: float,
    others: Sequence[Other],
    time_horizon_s: float,
    time_step_s: float,
) -> Vec2:
    """The new velocity of one agent: RVO2's computeNewVelocity over ``others`` as given
    (the caller picks and orders them, RVO2 sorts them by distance)."""
    lines = orca_lines(position, velocity, radius, others, time_horizon_s, time_step_s)
    fail, result = linear_program2(lines, max_speed, preferred, False)
    if fail < len(lines):
        result = linear_program3(lines, fail, max_speed, result)
    return result


def decide_orca(
    own: OwnState,
    goal_ne: Vec2,
    neighbours: Sequence[NeighbourEstimate],
    params: BehaviourParams,
    now: float,
) -> Decision:
    """One ORCA planner step (module docstring). Raises ValueError on non-finite input."""
    check_inputs(own, goal_ne)
    px, py = own.position_ne
    gx, gy = goal_ne
    own_hacc = params.gps_hacc_m if own.gps_hacc_m is None else own.gps_hacc_m
    setup = orca_setup(params, own_hacc)
    half_safety = 0.5 * params.safety_distance_m
    reach_sq = setup.neighbour_distance_m * setup.neighbour_distance_m

    near: list[tuple[float, NeighbourEstimate]] = []
    for nb in neighbours:
        qx, qy = nb.position_ne
        if not (math.isfinite(qx) and math.isfinite(qy)):
            raise ValueError(f"neighbour {nb.id}: non-finite position estimate")
        d_sq = (qx - px) * (qx - px) + (qy - py) * (qy - py)
        if d_sq < reach_sq:
            near.append((d_sq, nb))
    near.sort(key=lambda e: e[0])
    del near[MAX_NEIGHBOURS:]
    others = [
        Other(
            nb.position_ne,
            nb.velocity_ne,
            half_safety + 2.0 * (own_hacc if nb.gps_hacc_m is None else nb.gps_hacc_m),
        )
        for _, nb in near
    ]

    tgx, tgy = gx - px, gy - py
    goal_distance = math.hypot(tgx, tgy)
    f_goal = unit((tgx, tgy))
    v_max = params.max_speed_mps
    preferred = (f_goal[0] * v_max, f_goal[1] * v_max)
    if others:
        # Symmetry breaking (SYMMETRY_NUDGE): a hair to the right of the goal.
        lean = unit(
            (f_goal[0] - SYMMETRY_NUDGE * f_goal[1], f_goal[1] + SYMMETRY_NUDGE * f_goal[0])
        )
        preferred = (lean[0] * v_max, lean[1] * v_max)
    v_new = orca_velocity(
        own.position_ne,
        own.velocity_ne,
        preferred,
        v_max,
        setup.radius_m,
        others,
        setup.time_horizon_s,
        setup.time_step_s,
    )

    step = flight_step_m(params)
    changed = math.hypot(v_new[0] - preferred[0], v_new[1] - preferred[1]) > 1e-9
    speed = math.hypot(v_new[0], v_new[1])
    if not changed:
        direction = f_goal
        speed = v_max
        waypoint, step = straight_to_goal((px, py), (gx, gy), f_goal, goal_distance, step)
    elif speed < MIN_SPEED_MPS:
        direction = ZERO
        waypoint = (px, py)
        step = 0.0
        speed = MIN_SPEED_MPS
    else:
        direction = (v_new[0] / speed, v_new[1] / speed)
        waypoint = (px + step * direction[0], py + step * direction[1])
        speed = min(speed, v_max)
    if not (math.isfinite(waypoint[0]) and math.isfinite(waypoint[1])):
        raise ValueError("non-finite waypoint: a neighbour estimate holds NaN or infinity")

    ds = params.safety_distance_m
    dr = params.reaction_distance_m
    risky = tuple(
        RiskyNeighbour(nb.id, nb.distance_m, risk(nb.distance_m, ds, dr)) for _, nb in near
    )
    closest = near[0][1].id if near else None
    return Decision(
        time_s=now,
        waypoint_ne=waypoint,
        speed_mps=speed,
        direction_ne=direction,
        flight_step_m=step,
        goal_distance_m=goal_distance,
        arrived=goal_distance <= params.goal_tolerance_m,
        flocking=False,
        member_ids=(),
        risky=risky,
        blocking=False,
        theta_deg=0.0,
        closest_risky_id=closest,
        f_rep_ne=ZERO,
        f_goal_ne=f_goal,
        f_anti_ne=(v_new[0] - preferred[0], v_new[1] - preferred[1]) if changed else ZERO,
        f_members_ne=ZERO,
        f_flock_goal_ne=ZERO,
        in_street=None,
        reflected=False,
    )
