"""An artificial potential field (Khatib 1986), the classic baseline of issue #15.

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Sequence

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

__all__ = ["EQUILIBRIUM_SHARE", "MIN_FORCE", "MIN_SPEED_MPS", "decide_potential_field", "gain"]

#: Where one neighbour's repulsion balances the attraction, as a share of the reaction
#: distance outside the safety distance (0: at the safety distance itself).
EQUILIBRIUM_SHARE = 0.25

#: Below this resultant the UAV holds where it is (the field's minimum).
MIN_FORCE = 1e-3

#: The offboard setpoint's speed must be > 0.
MIN_SPEED_MPS = 0.05

#: A neighbour estimated closer than this counts as this close (no division by zero).
MIN_RHO_M = 0.1


def gain(params: BehaviourParams) -> float:
    """η, so that one neighbour at ρ* repels exactly as hard as the goal attracts."""
    rho0 = params.safety_distance_m + params.reaction_distance_m
    rho_eq = params.safety_distance_m + EQUILIBRIUM_SHARE * params.reaction_distance_m
    return rho_eq * rho_eq / (1.0 / rho_eq - 1.0 / rho0)


def decide_potential_field(
    own: OwnState,
    goal_ne: Vec2,
    neighbours: Sequence[NeighbourEstimate],
    params: BehaviourParams,
    now: float,
) -> Decision:
    """One potential-field step (module docstring). Raises ValueError on non-finite input."""
    check_inputs(own, goal_ne)
    px, py = own.position_ne
    gx, gy = goal_ne
    ds = params.safety_distance_m
    dr = params.reaction_distance_m
    rho0 = ds + dr
    eta = gain(params)
    tgx, tgy = gx - px, gy - py
    goal_distance = math.hypot(tgx, tgy)
    f_goal = unit((tgx, tgy))

    frx = fry = 0.0
    risky: list[RiskyNeighbour] = []
    closest_d = math.inf
    closest_id: int | None = None
    for nb in neighbours:
        rho = nb.distance_m
        if not math.isfinite(rho):
            raise ValueError(f"neighbour {nb.id}: non-finite distance estimate")
        if rho >= rho0:
            continue
        ox, oy = nb.offset_ne
        h = math.hypot(ox, oy)
        r = max(rho, MIN_RHO_M)
        mag = eta * (1.0 / r - 1.0 / rho0) / (r * r)
        if h >= EPS:
            frx += ox / h * mag
            fry += oy / h * mag
        risky.append(RiskyNeighbour(nb.id, rho, risk(rho, ds, dr)))
        if rho < closest_d:
            closest_d = rho
            closest_id = nb.id

    fx = f_goal[0] + frx
    fy = f_goal[1] + fry
    f = math.hypot(fx, fy)
    step = flight_step_m(params)
    v_max = params.max_speed_mps
    if not risky:
        direction = f_goal
        speed = v_max
        waypoint, step = straight_to_goal((px, py), (gx, gy), f_goal, goal_distance, step)
    elif f < MIN_FORCE:
        direction = ZERO
        waypoint = (px, py)
        step = 0.0
        speed = MIN_SPEED_MPS
    else:
        direction = (fx / f, fy / f)
        speed = max(v_max * min(1.0, f), MIN_SPEED_MPS)
        waypoint = (px + step * direction[0], py + step * direction[1])
    if not (math.isfinite(waypoint[0]) and math.isfinite(waypoint[1])):
        raise ValueError("non-finite waypoint: a neighbour estimate holds NaN or infinity")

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
        risky=tuple(risky),
        blocking=False,
        theta_deg=0.0,
        closest_risky_id=closest_id,
        f_rep_ne=(frx, fry),
        f_goal_ne=f_goal,
        f_anti_ne=(frx, fry),
        f_members_ne=ZERO,
        f_flock_goal_ne=ZERO,
        in_street=None,
        reflected=False,
    )
