"""The planner: collision avoidance (SPEC §3) and flocking with avoidance (SPEC §5).

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

from swarm_agent.core import crowd
from swarm_agent.core.distances import braking_distance_m, flight_step_m
from swarm_agent.core.neighbours import NeighbourEstimate, OwnState, Vec2
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.vec import EPS, ZERO, cos_sim, rot_right, unit

__all__ = [
    "APPROACH_SHARE",
    "APPROACH_SPEED_MPS",
    "BLOCKING_SIMILARITY",
    "SLIDE_SPEED_MPS",
    "SLIDE_STEP_SHARE",
    "Decision",
    "RiskyNeighbour",
    "check_inputs",
    "decide",
    "risk",
    "straight_to_goal",
]

#: A flock member limits the flight step (4.33–4.36) only when it is ahead by more than
#: this cosine (θ < 84°). Literally "cos θ > 0" lets a member beside me (θ ≈ 90°) that is a
#: hair closer than the desired distance freeze me (step 0) — and, symmetrically, it too:
#: two members abreast at the desired distance, the flock's own equilibrium, deadlock.
#: Members beside me are kept at the desired distance by the members force instead.
AHEAD_COS = 0.1

#: Least speed, as a share of max speed, after the no-backwards reflection (4.38).
#: The formula alone gives 0 when new_dir points straight back, and a flock in a line
#: (the leader pulled back by the last member, each follower blocked by the step rule
#: behind a member closer than desired) then waits for ever.
REFLECTED_SPEED_FLOOR = 0.2

#: A flock member ahead that blocks the flight step (4.33–4.36) to less than this share of
#: the normal step is slid past: the UAV flies along the tangent of that member (its
#: right-hand side when the member is dead ahead), which does not bring the two closer.
#: Not while avoiding a collision: the tangent may point at the risky neighbour. Without
#: it three members strung out in a file deadlock (docs/decisions.md, #13).
SLIDE_STEP_SHARE = 0.25
#: The speed of a slide (m/s, or max speed if lower; chosen by measurement,
#: docs/decisions.md, #13).
SLIDE_SPEED_MPS = 0.5

#: A flock member ahead that is itself moving towards me faster than APPROACH_SPEED_MPS
#: closes the gap too: my flight step to the desired distance from it (4.33–4.36) is only
#: APPROACH_SHARE of that gap (taken literally, the rule gives each of two converging
#: members the whole gap; docs/decisions.md, #13).
APPROACH_SHARE = 0.5
APPROACH_SPEED_MPS = 0.1

#: See :func:`final_radius`.
FINAL_APPROACH_SHARE = 1.0

#: Blocking test (4.6): the repulsion blocks the goal when cos_sim(F_rep, F_goal) ≤ this.
BLOCKING_SIMILARITY = -0.7


class RiskyNeighbour(NamedTuple):
    """A neighbour inside the reaction zone's outer border that is not excluded (SPEC §3.1)."""

    id: int
    distance_m: float
    """‖d_j^e‖, the estimated distance at its next message."""
    risk: float
    """f_risk(x_j) = 1 − x_j², in [0, 1]."""


@dataclass(frozen=True, slots=True)
class Decision:
    """What the planner decided at ``time_s``, and why.

    Vectors are (north, east). Forces are those of SPEC §3 and §5; the flocking ones
    (``f_members_ne``, ``f_flock_goal_ne``) are zero and ``in_street`` is None when
    the UAV is not flocking.
    """

    time_s: float
    """The ``now`` the decision was made for."""
    waypoint_ne: Vec2
    """Position setpoint, metres north/east of the origin (altitude is held)."""
    speed_mps: float
    """Speed limit to send with the setpoint, in [0, max_speed]."""
    direction_ne: Vec2
    """Unit flight direction (zero when there is nowhere to go)."""
    flight_step_m: float
    """Distance from the current position to the waypoint."""
    goal_distance_m: float
    """‖g − p‖."""
    arrived: bool
    """Alone: goal distance ≤ goal_tolerance_m; flocking: ≤ max_flock_distance_m (§5.7)."""
    flocking: bool
    """own.flock ≠ 0: the §5 rules were used."""
    member_ids: tuple[int, ...]
    """Ids of the flock members seen."""
    risky: tuple[RiskyNeighbour, ...]
    """Risky neighbours, in input order."""
    blocking: bool
    """The repulsion blocks the way to the goal (4.6): the torque branch was taken."""
    theta_deg: float
    """Right turn of the goal direction (4.7); 0 when not blocking."""
    closest_risky_id: int | None
    """The closest risky neighbour, or None."""
    f_rep_ne: Vec2
    """F_rep (4.4)."""
    f_goal_ne: Vec2
    """F_goal = unit(g − p) (4.5)."""
    f_anti_ne: Vec2
    """F_anti (4.9): unit(F_torque) when blocking, F_rep otherwise, zero without risk."""
    f_members_ne: Vec2
    """F_members (4.24)."""
    f_flock_goal_ne: Vec2
    """F_flock_goal (4.28)."""
    in_street: bool | None
    """Inside the virtual street (4.28); None when not flocking."""
    reflected: bool
    """The direction pointed backwards and was reflected (4.30–4.32)."""
    slid: bool = False
    """A flock member ahead blocked the step and the UAV slid past it (SLIDE_STEP_SHARE)."""
    speed_rule: str = ""
    """Why the speed or step was cut by the crowd guard (:mod:`swarm_agent.core.crowd`):
    "" not cut, "slow" (a share of a gap limits it), "stop" (no way free: braking to wait)."""
    speed_limited_by: int | None = None
    """The neighbour whose gap cut the speed or the step."""
    extra_turn_deg: float = 0.0
    """Right turn added by the guard beyond the seed's rules (the chosen way was blocked)."""
    free_m: float = math.inf
    """Free distance along the direction (the guard's; inf when nothing is ahead)."""
    final_approach: bool = False
    """Near the goal the guard let it fly straight in (FINAL_APPROACH_SHARE)."""

    def to_log_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict: vectors as [north, east] lists, risky as a list of dicts."""
        return {
            "time_s": self.time_s,
            "waypoint_ne": list(self.waypoint_ne),
            "speed_mps": self.speed_mps,
            "direction_ne": list(self.direction_ne),
            "flight_step_m": self.flight_step_m,
            "goal_distance_m": self.goal_distance_m,
            "arrived": self.arrived,
            "flocking": self.flocking,
            "member_ids": list(self.member_ids),
            "risky": [{"id": r.id, "distance_m": r.distance_m, "risk": r.risk} for r in self.risky],
            "blocking": self.blocking,
            "theta_deg": self.theta_deg,
            "closest_risky_id": self.closest_risky_id,
            "f_rep_ne": list(self.f_rep_ne),
            "f_goal_ne": list(self.f_goal_ne),
            "f_anti_ne": list(self.f_anti_ne),
            "f_members_ne": list(self.f_members_ne),
            "f_flock_goal_ne": list(self.f_flock_goal_ne),
            "in_street": self.in_street,
            "reflected": self.reflected,
            "slid": self.slid,
            "speed_rule": self.speed_rule,
            "speed_limited_by": self.speed_limited_by,
            "extra_turn_deg": self.extra_turn_deg,
            "free_m": self.free_m if math.isfinite(self.free_m) else None,
            "final_approach": self.final_approach,
        }


def risk(distance_m: float, safety_distance_m: float, reaction_distance_m: float) -> float:
    """f_risk(x) = 1 − x² with x = clip((d − d_safety)/d_reaction, 0, 1) (4.1, 4.2)."""
    x = (distance_m - safety_distance_m) / reaction_distance_m
    x = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
    return 1.0 - x * x


class _Avoidance(NamedTuple):
    risky: tuple[RiskyNeighbour, ...]
    f_rep: Vec2
    closest_id: int | None
    closest_risk: float


class _Members(NamedTuple):
    f_sum: Vec2
    """Σ F_m."""
    f_max: float
    """max ‖F_m‖."""
    goal_sum: Vec2
    """Σ (g − p_m^e)."""


class _Flocked(NamedTuple):
    """What the flocking rules (SPEC §5) made of the direction, speed and step."""

    direction: Vec2
    speed: float
    step: float
    f_members: Vec2
    f_flock_goal: Vec2
    in_street: bool | None
    reflected: bool
    slid: bool


class _Guarded(NamedTuple):
    """What the crowd guard made of the direction, speed and step."""

    direction: Vec2
    speed: float
    step: float
    rule: str
    limited_by: int | None
    extra_turn: float
    free: float
    final: bool


def decide(
    own: OwnState,
    goal_ne: Vec2,
    neighbours: Sequence[NeighbourEstimate],
    params: BehaviourParams,
    now: float,
) -> Decision:
    """One planner step: the next waypoint and speed limit for ``own`` flying to ``goal_ne``.

    ``neighbours`` are estimates at their next message (SPEC §2).
    Raises ValueError on non-finite own state, goal or flock-member estimates.
    """
    check_inputs(own, goal_ne)
    px, py = own.position_ne
    gx, gy = goal_ne

    tgx = gx - px
    tgy = gy - py
    goal_distance = math.hypot(tgx, tgy)
    f_goal = unit((tgx, tgy))
    flocking = own.flock != 0

    # Who is who (fig. 4.12). Far-away others are dropped here, cheaply, before any maths.
    radius = params.safety_distance_m + params.reaction_distance_m
    members: list[NeighbourEstimate] = []
    candidates: list[NeighbourEstimate] = []
    others: list[NeighbourEstimate] = []
    own_flock = own.flock
    for nb in neighbours:
        if flocking and nb.flock == own_flock:
            members.append(nb)
        else:
            others.append(nb)
            if nb.distance_m < radius:
                candidates.append(nb)

    # --- Collision avoidance, SPEC §3 -------------------------------------------------
    if not candidates:
        av = _Avoidance((), ZERO, None, 0.0)
    else:
        av = _avoidance(candidates, own, (tgx, tgy), params)

    blocking = False
    theta_deg = 0.0
    if not av.risky:
        f_anti = ZERO
        new_dir = f_goal
    elif cos_sim(av.f_rep, f_goal) <= BLOCKING_SIMILARITY:
        blocking = True
        theta = 0.5 * math.pi * av.closest_risk
        theta_deg = math.degrees(theta)
        f_anti = unit(rot_right(f_goal, theta))
        new_dir = f_anti
    else:
        f_anti = av.f_rep
        new_dir = unit((f_anti[0] + f_goal[0], f_anti[1] + f_goal[1]))

    step = flight_step_m(params)
    if goal_distance < step:
        step = goal_distance
    max_speed = params.max_speed_mps

    # --- Flocking and its combination with avoidance, SPEC §5 ---------------------------
    if flocking:
        fl = _flock(members, goal_ne, (tgx, tgy), f_goal, f_anti, step, av.risky, params)
    else:
        fl = _Flocked(new_dir, max_speed, step, ZERO, ZERO, None, False, False)

    # --- The crowd guard: slow down, turn further right, or stop (beyond the seed) ------
    g = _guarded(own, goal_ne, f_goal, goal_distance, flocking, others, fl, params)

    direction = g.direction
    step = g.step
    if goal_distance < EPS:
        waypoint: Vec2 = (gx, gy)
    elif step >= goal_distance and direction == f_goal:
        waypoint = (gx, gy)  # exactly the goal, not a rounding error past it
    else:
        waypoint = (px + step * direction[0], py + step * direction[1])
    if not (math.isfinite(waypoint[0]) and math.isfinite(waypoint[1])):
        raise ValueError("non-finite waypoint: a neighbour estimate holds NaN or infinity")

    if flocking:
        arrived = goal_distance <= params.max_flock_distance_m
    else:
        arrived = goal_distance <= params.goal_tolerance_m

    return Decision(
        time_s=now,
        waypoint_ne=waypoint,
        speed_mps=g.speed,
        direction_ne=direction,
        flight_step_m=step,
        goal_distance_m=goal_distance,
        arrived=arrived,
        flocking=flocking,
        member_ids=tuple(m.id for m in members),
        risky=av.risky,
        blocking=blocking,
        theta_deg=theta_deg,
        closest_risky_id=av.closest_id,
        f_rep_ne=av.f_rep,
        f_goal_ne=f_goal,
        f_anti_ne=f_anti,
        f_members_ne=fl.f_members,
        f_flock_goal_ne=fl.f_flock_goal,
        in_street=fl.in_street,
        reflected=fl.reflected,
        slid=fl.slid,
        speed_rule=g.rule,
        speed_limited_by=g.limited_by,
        extra_turn_deg=g.extra_turn,
        free_m=g.free,
        final_approach=g.final,
    )


def _flock(
    members: Sequence[NeighbourEstimate],
    goal_ne: Vec2,
    to_goal: Vec2,
    f_goal: Vec2,
    f_anti: Vec2,
    step: float,
    risky: tuple[RiskyNeighbour, ...],
    params: BehaviourParams,
) -> _Flocked:
    """SPEC §5: the members force, the virtual street, the combination with avoidance
    (fig. 4.12), no flying backwards and the members' flight step."""
    tgx, tgy = to_goal
    max_speed = params.max_speed_mps
    speed = max_speed
    reflected = False
    slid = False
    if not members:
        ms = _Members(ZERO, 0.0, ZERO)
    else:
        ms = _member_forces(members, goal_ne, params, f_goal)
    f_members = _scaled_unit(ms.f_sum, ms.f_max)

    # Virtual street (4.25–4.28).
    ax = tgx + ms.goal_sum[0]
    ay = tgy + ms.goal_sum[1]
    axis_len = math.hypot(ax, ay)
    if axis_len < EPS:
        in_street = False
    else:
        # ‖g − p‖·sin(angle(g − p, axis)) = |(g − p) × axis| / ‖axis‖.
        d_axis = abs(tgx * ay - tgy * ax) / axis_len
        in_street = 2.0 * d_axis <= params.street_width_m
    f_flock_goal = (ax / axis_len, ay / axis_len) if in_street else f_goal

    # Combination (fig. 4.12, 4.29).
    fmx = f_members[0] + f_anti[0]
    fmy = f_members[1] + f_anti[1]
    w = 1.0 - math.hypot(fmx, fmy)
    if w < 0.0:
        w = 0.0
    n = unit((fmx + w * f_flock_goal[0], fmy + w * f_flock_goal[1]))

    # No flying backwards (4.30–4.32, 4.38).
    if cos_sim(n, f_flock_goal) < 0.0:
        k = n[0] * f_flock_goal[0] + n[1] * f_flock_goal[1]
        proj = (k * f_flock_goal[0], k * f_flock_goal[1])
        n = (n[0] - 2.0 * proj[0], n[1] - 2.0 * proj[1])
        speed = max_speed * (1.0 - (proj[0] * proj[0] + proj[1] * proj[1]))
        speed = min(max(speed, REFLECTED_SPEED_FLOOR * max_speed), max_speed)
        reflected = True
    direction = n

    # Flight step: do not come closer than the desired distance to members ahead (4.33–4.36).
    if members:
        member_step, blocker = _member_step(members, direction, params)
        if member_step < SLIDE_STEP_SHARE * step and blocker is not None and not risky:
            # Slide past the member that blocks (SLIDE_STEP_SHARE).
            bx, by = blocker
            k = direction[0] * bx + direction[1] * by
            tx, ty = direction[0] - k * bx, direction[1] - k * by
            if math.hypot(tx, ty) < 0.05:
                tx, ty = -by, bx  # dead ahead: pass on its right (R(90°)·u)
            tangent = unit((tx, ty))
            # Never against the flock goal (4.30–4.32): then it waits, as the rule says.
            backwards = tangent[0] * f_flock_goal[0] + tangent[1] * f_flock_goal[1] < 0.0
            slide_step, _ = _member_step(members, tangent, params)
            if slide_step > member_step and not backwards:
                direction = tangent
                member_step = slide_step
                slid = True
                speed = min(speed, SLIDE_SPEED_MPS)
        if member_step < step:
            step = member_step
    return _Flocked(direction, speed, step, f_members, f_flock_goal, in_street, reflected, slid)


def _guarded(
    own: OwnState,
    goal_ne: Vec2,
    f_goal: Vec2,
    goal_distance: float,
    flocking: bool,
    others: Sequence[NeighbourEstimate],
    fl: _Flocked,
    params: BehaviourParams,
) -> _Guarded:
    """The crowd guard (``core/crowd.py``) on the chosen direction: slow down, turn
    further right, or stop; near the goal, straight in when it allows (final approach)."""
    direction, speed, step = fl.direction, fl.speed, fl.step
    unchanged = _Guarded(direction, speed, step, "", None, 0.0, math.inf, False)
    if not others:
        return unchanged
    hacc = own.gps_hacc_m if own.gps_hacc_m is not None else params.gps_hacc_m
    gs = crowd.gaps(
        own.position_ne, own.down_m, hacc, others, params, _reach_m(params), own.id, goal_ne
    )
    if not gs:
        return unchanged
    max_speed = params.max_speed_mps
    final = False
    g: crowd.Guard | None = None
    if not flocking and direction != f_goal and goal_distance <= final_radius(params):
        # Final approach: straight in when the guard lets it (FINAL_APPROACH).
        g = crowd.guard(f_goal, max_speed, step, gs, params, own.velocity_ne)
        accept = crowd.ACCEPT_SPEED_SHARE * max_speed
        if g.extra_turn_deg == 0.0 and g.speed_mps >= accept and g.step_m > 0.0:
            final = True
            direction = f_goal
            speed = max_speed
        else:
            g = None
    if g is None:
        g = crowd.guard(
            direction,
            speed,
            step,
            gs,
            params,
            own.velocity_ne,
            fl.f_flock_goal if flocking else None,
        )
    if not (g.speed_mps < speed or g.step_m < step or g.extra_turn_deg):
        return _Guarded(direction, speed, step, "", None, 0.0, g.free_m, final)
    rule = "slow"
    speed = g.speed_mps
    if speed < crowd.MIN_SETPOINT_SPEED_MPS:
        speed = crowd.MIN_SETPOINT_SPEED_MPS
        rule = "stop"
    return _Guarded(
        g.direction, speed, g.step_m, rule, g.limited_by, g.extra_turn_deg, g.free_m, final
    )


def final_radius(params: BehaviourParams) -> float:
    """Within this distance of its goal a UAV alone flies straight in whenever the crowd
    guard allows at least half of max speed that way (``FINAL_APPROACH_SHARE`` of the
    reaction distance), instead of following the seed's repulsion and torque: near a
    goal they kept a UAV circling a neighbour that hovered beside it (random traffic of
    30, 1 of 30 UAVs at 5× its ideal time)."""
    return FINAL_APPROACH_SHARE * params.reaction_distance_m


def _reach_m(params: BehaviourParams) -> float:
    """How far ahead a gap can bind: the flight step, or stopping from max speed."""
    return _reach(
        params.max_speed_mps, params.max_accel_mps2, params.jerk_mps3, params.planner_period_s
    )


@lru_cache(maxsize=64)
def _reach(vmax: float, accel: float, jerk: float, period_s: float) -> float:
    stop = braking_distance_m(vmax, accel, jerk) + vmax * crowd.LATENCY_S
    return max(stop, braking_distance_m(vmax, accel, jerk) + vmax * period_s)


def check_inputs(own: OwnState, goal_ne: Vec2) -> None:
    """ValueError naming the first non-finite one of own position, velocity and goal
    (every planner's precondition)."""
    for name, v in (
        ("own.position_ne", own.position_ne),
        ("own.velocity_ne", own.velocity_ne),
        ("goal_ne", goal_ne),
    ):
        if not (math.isfinite(v[0]) and math.isfinite(v[1])):
            raise ValueError(f"{name}: must be finite, got {v!r}")


def straight_to_goal(
    position: Vec2, goal: Vec2, f_goal: Vec2, goal_distance: float, step: float
) -> tuple[Vec2, float]:
    """The waypoint and step of a UAV that flies straight at its goal: one flight step
    along ``f_goal``, or the goal itself when it is that close (the baselines' free way)."""
    if goal_distance <= step:
        return goal, goal_distance
    return (position[0] + step * f_goal[0], position[1] + step * f_goal[1]), step


def _scaled_unit(v: Vec2, k: float) -> Vec2:
    u = unit(v)
    return (u[0] * k, u[1] * k)


# --- per-neighbour maths -------------------------------------------------------------


def _avoidance(
    candidates: Sequence[NeighbourEstimate],
    own: OwnState,
    to_goal: Vec2,
    params: BehaviourParams,
) -> _Avoidance:
    px, py = own.position_ne
    vx, vy = own.velocity_ne
    tgx, tgy = to_goal
    ds = params.safety_distance_m
    dr = params.reaction_distance_m
    frx = fry = 0.0
    risky: list[RiskyNeighbour] = []
    closest_d = math.inf
    closest_id: int | None = None
    closest_risk = 0.0
    for nb in candidates:
        qx, qy = nb.position_ne
        wx, wy = nb.velocity_ne
        # §3.1: flying away from me and not on my way to the goal → no risk.
        if (px - qx) * (vx - wx) + (py - qy) * (vy - wy) > 0.0 and (qx - px) * tgx + (
            qy - py
        ) * tgy <= 0.0:
            continue
        d = nb.distance_m
        x = (d - ds) / dr
        x = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
        r = 1.0 - x * x
        ox, oy = nb.offset_ne
        h = math.hypot(ox, oy)
        if h >= EPS:
            frx += ox / h * r
            fry += oy / h * r
        risky.append(RiskyNeighbour(nb.id, d, r))
        if d < closest_d:
            closest_d = d
            closest_id = nb.id
            closest_risk = r
    return _Avoidance(tuple(risky), (frx, fry), closest_id, closest_risk)


def _member_forces(
    members: Sequence[NeighbourEstimate], goal: Vec2, params: BehaviourParams, forward: Vec2
) -> _Members:
    desired = params.desired_flock_distance_m
    fr = params.flock_range
    own_goals = params.flocking == "dynamic"  # members of a dynamic flock have their own goals
    gx, gy = goal
    sx = sy = 0.0
    f_max = 0.0
    ax = ay = 0.0
    for m in members:
        d = m.distance_m
        ex, ey = m.estimated_position_ne
        if not (math.isfinite(d) and math.isfinite(ex) and math.isfinite(ey)):
            raise ValueError(f"flock member {m.id}: non-finite estimate")
        if own_goals and m.goal_ne is not None:
            ax += m.goal_ne[0] - ex
            ay += m.goal_ne[1] - ey
        else:
            ax += gx - ex
            ay += gy - ey
        ox, oy = m.offset_ne
        h = math.hypot(ox, oy)
        if h < EPS:
            continue  # on top of me: no direction to push along
        x = (d - desired) / fr
        x = -1.0 if x < -1.0 else 1.0 if x > 1.0 else x
        mag = x * abs(x)  # +x² too far (attraction), −x² too close (repulsion)
        if own_goals and mag > 0.0 and ox * forward[0] + oy * forward[1] > 0.0:
            mag = 0.0  # a dynamic flock does not wait for members behind (docs/decisions.md)
        # Towards the member: member − me = −d_m^e.
        sx -= ox / h * mag
        sy -= oy / h * mag
        if abs(mag) > f_max:
            f_max = abs(mag)
    return _Members((sx, sy), f_max, (ax, ay))


def _member_step(
    members: Sequence[NeighbourEstimate], direction: Vec2, params: BehaviourParams
) -> tuple[float, Vec2 | None]:
    """The flight step members ahead allow along ``direction``, and unit(member − me) of
    the member that sets it (None when no member is ahead)."""
    desired = params.desired_flock_distance_m
    nx, ny = direction
    best = math.inf
    blocker: Vec2 | None = None
    for m in members:
        ox, oy = m.offset_ne
        h = math.hypot(ox, oy)
        if h < EPS:
            continue
        c = -(nx * ox + ny * oy) / h  # cos of the angle between n and member − me
        if c > AHEAD_COS:
            s = (m.distance_m - desired) / c
            if s > 0.0 and (m.velocity_ne[0] * ox + m.velocity_ne[1] * oy) / h > APPROACH_SPEED_MPS:
                s *= APPROACH_SHARE  # it comes my way: it takes its share of the gap
            if s < best:
                best = s
                blocker = (-ox / h, -oy / h)
    return (best if best > 0.0 else 0.0), blocker
