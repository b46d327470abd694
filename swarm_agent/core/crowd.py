"""Speed adaptation and the last-resort braking rule (beyond the seed, SPEC §5.9).
Pure: no clock, no I/O.

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Iterable
from functools import lru_cache
from typing import NamedTuple

from swarm_agent.core.distances import braking_distance_m
from swarm_agent.core.neighbours import NeighbourEstimate, Vec2
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.vec import EPS, rot_right

__all__ = [
    "ACCEPT_SPEED_SHARE",
    "LATENCY_S",
    "MIN_SETPOINT_SPEED_MPS",
    "TURN_STEP_DEG",
    "Gap",
    "Guard",
    "free_distance",
    "gaps",
    "guard",
    "overrun",
    "stop_speed",
]

#: Time from the instant a position is measured to the vehicle acting on a new
#: setpoint: GPS update (≈0.3 s, SPEC §8), one planner period and the setpoint stream.
LATENCY_S = 0.5
#: Extra right turns tried, in steps of this many degrees, when the chosen direction
#: does not allow ACCEPT_SPEED_SHARE of max speed.
TURN_STEP_DEG = 15.0
#: Up to this much extra right turn (degrees): half a turn, so flying away is allowed.
MAX_EXTRA_TURN_DEG = 180.0
#: A direction that allows at least this share of max speed is taken as it is.
ACCEPT_SPEED_SHARE = 0.5
#: The speed limit sent when the guard stops the UAV (autopilots refuse 0).
MIN_SETPOINT_SPEED_MPS = 0.1
#: Share of a free gap this UAV may use; the neighbour, running the same rule, uses the
#: rest (reciprocal: both slow, neither waits for the other).
GAP_SHARE = 0.5
#: The share of the UAV with the right of way when two goals conflict (see ``gaps``).
PRIORITY_SHARE = 0.85


class Gap(NamedTuple):
    """One neighbour as the guard sees it."""

    id: int
    ux: float
    """Unit vector from me to the neighbour, north."""
    uy: float
    """Unit vector from me to the neighbour, east."""
    allowed_m: float
    """How far I may close on it along (ux, uy) and still be able to stop in time."""
    distance_m: float
    """Distance now (3-D when both heights are known)."""
    margin_m: float
    """Safety distance + 2σ of the GPS error of the distance + dead-reckoning uncertainty."""


class Guard(NamedTuple):
    """What the guard made of a direction."""

    direction: Vec2
    speed_mps: float
    step_m: float
    limited_by: int | None
    """The neighbour whose gap set the speed or step; None when nothing did."""
    extra_turn_deg: float
    """How much further right than the seed's rules the UAV turned."""
    free_m: float
    """Free distance along the direction (inf when nothing is ahead)."""


def gaps(
    own_position: Vec2,
    own_down: float | None,
    own_hacc: float,
    neighbours: Iterable[NeighbourEstimate],
    params: BehaviourParams,
    reach_m: float,
    own_id: int = 0,
    own_goal: Vec2 | None = None,
) -> list[Gap]:
    """The gaps to ``neighbours`` that could bind within ``reach_m`` of flight.

    Two UAVs whose goals are too close for both to hover there at once (closer than the
    gap's margin plus the goal tolerance) do not share their gap equally: the lower id
    has the right of way (:data:`PRIORITY_SHARE`), an order both derive from the same
    broadcast goals and ids, so that one of them gets to its goal and lands first.
    """
    px, py = own_position
    ds = params.safety_distance_m
    accel = params.max_accel_mps2
    tol = params.goal_tolerance_m
    vmax = params.max_speed_mps
    out: list[Gap] = []
    base = ds + _GPS_K * own_hacc
    half_accel = 0.5 * accel
    beyond = reach_m / GAP_SHARE
    for nb in neighbours:
        if nb.mission_state == _DONE:
            continue  # landed and disarmed: no longer in anybody's way
        qx, qy = nb.position_ne
        dx = qx - px
        dy = qy - py
        age = nb.age_s
        stray = half_accel * age * age + VELOCITY_ERROR_MPS * age
        nb_hacc = own_hacc if nb.gps_hacc_m is None else nb.gps_hacc_m
        widest = base + _GPS_K * nb_hacc + stray  # ≥ the margin below
        # Goals too close for both: the lower id has the right of way (see above).
        goal = nb.goal_ne
        goal_gap = math.inf if own_goal is None or goal is None else math.dist(own_goal, goal)
        if goal_gap >= widest + tol:
            # Quick reject: even the widest margin leaves this one out of reach.
            far = widest + beyond
            if dx * dx + dy * dy > far * far:
                continue
        h = math.hypot(dx, dy)
        wx, wy = nb.velocity_ne
        cap = (vmax + math.hypot(wx, wy)) * age
        if stray > cap:
            stray = cap
        margin = ds + _GPS_K * math.hypot(own_hacc, nb_hacc) + stray
        if own_down is not None and nb.down_m is not None:
            dz = nb.down_m - own_down
            d = math.sqrt(h * h + dz * dz)
        else:
            d = h
        share = GAP_SHARE
        if goal_gap < margin + tol:
            share = PRIORITY_SHARE if own_id < nb.id else 1.0 - PRIORITY_SHARE
            if own_id > nb.id and nb.mission_state not in _DOWN:
                # Keep clear of its goal until it has landed there.
                keep = _keep_out(nb, own_position, own_down, margin, reach_m)
                if keep is not None:
                    out.append(keep)
        if h < EPS:
            continue  # right above or below me: no horizontal direction closes on it
        ux = dx / h
        uy = dy / h
        allowed = share * (d - margin)
        away = wx * ux + wy * uy  # its speed away from me
        if away > 0.0:
            # It needs its braking distance to stop (or to turn back) — counted from where
            # it last reported, since it may have been braking ever since.
            w = math.hypot(wx, wy)
            reach_stop = _brake(w, accel, params.jerk_mps3) / w - age
            sx = dx + wx * reach_stop
            sy = dy + wy * reach_stop
            hs = math.hypot(sx, sy)
            ds2 = hs * hs + (d * d - h * h)  # the same height difference
            allowed = share * (math.sqrt(ds2) - margin + stray)
            if hs >= EPS:
                ux = sx / hs
                uy = sy / hs
        if allowed > reach_m:
            continue
        out.append(Gap(nb.id, ux, uy, allowed, d, margin))
    return out


#: The GPS term of the margin: 3σ of the error of a distance between two GPS fixes whose
#: horizontal accuracies are DRMS figures h1, h2 (per axis σ = h/√2): 3·hypot(h1, h2)/√2.
#: 3σ, not 2σ: a crowd run has hundreds of close encounters, and 2σ (2.3 % one-sided)
#: let a pair through in random traffic of 24 (4.3 m).
GPS_SIGMAS = 3.0
_GPS_K = GPS_SIGMAS / math.sqrt(2.0)
#: Velocity error of a GPS fix (SPEC §8: 2σ ±0.42 m/s): a neighbour's dead-reckoned
#: position drifts by this much per second of age.
VELOCITY_ERROR_MPS = 0.42

#: Mission states in which a UAV no longer claims its goal (LANDING is still airborne
#: there, but its height is in the gap), by value: LANDING, DONE.
_DOWN = frozenset({5, 6})
_DONE = 6


def _keep_out(
    nb: NeighbourEstimate, own_position: Vec2, own_down: float | None, margin: float, reach: float
) -> Gap | None:
    """A standing gap around ``nb``'s goal, at its height, for a UAV that must wait."""
    assert nb.goal_ne is not None
    dx = nb.goal_ne[0] - own_position[0]
    dy = nb.goal_ne[1] - own_position[1]
    h = math.hypot(dx, dy)
    if h < EPS:
        return None
    if own_down is not None and nb.down_m is not None:
        dz = nb.down_m - own_down
        d = math.sqrt(h * h + dz * dz)
    else:
        d = h
    allowed = d - margin  # the goal does not move: the whole gap is mine
    if allowed > reach:
        return None
    return Gap(-nb.id, dx / h, dy / h, allowed, d, margin)


def free_distance(gs: Iterable[Gap], direction: Vec2) -> tuple[float, int | None]:
    """How far along ``direction`` before some gap is used up, and whose."""
    nx, ny = direction
    best = math.inf
    who: int | None = None
    for g in gs:
        c = nx * g.ux + ny * g.uy
        if c <= 1e-6:
            continue  # not closing on it
        s = g.allowed_m / c if g.allowed_m > 0.0 else 0.0
        if s < best:
            best = s
            who = g.id
    return best, who


@lru_cache(maxsize=64)
def _stop_terms(accel: float, jerk: float, latency: float) -> tuple[float, float, float, float]:
    t1 = accel / jerk
    c = accel * accel / (2.0 * jerk)  # the speed below which the jerk ramp alone stops
    d_c = braking_distance_m(c, accel, jerk) + c * latency
    k = 2.0 / 3.0 * math.sqrt(2.0 / jerk)  # low speeds: braking = k·v^1.5
    return t1, c, d_c, k


def stop_speed(distance_m: float, params: BehaviourParams, latency_s: float = LATENCY_S) -> float:
    """The highest speed from which the UAV stops within ``distance_m``: the inverse of
    ``braking_distance_m(v) + v·latency`` (SPEC §4's jerk-limited braking)."""
    if distance_m <= 0.0:
        return 0.0
    if math.isinf(distance_m):
        return math.inf
    a = params.max_accel_mps2
    j = params.jerk_mps3
    t1, c, d_c, k = _stop_terms(a, j, latency_s)
    if distance_m >= d_c:
        # (v − c)²/(2a) + v·t1 − j·t1³/6 + v·τ = D, a quadratic in v.
        qa = 1.0 / (2.0 * a)
        qb = t1 - c / a + latency_s
        qc = c * c / (2.0 * a) - j * t1**3 / 6.0 - distance_m
        return (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    # k·v^1.5 + τ·v = D: Newton in y = sqrt(v) on k·y³ + τ·y² − D, from above.
    y = math.sqrt(c)
    for _ in range(30):
        f = k * y * y * y + latency_s * y * y - distance_m
        df = 3.0 * k * y * y + 2.0 * latency_s * y
        if df <= 0.0:
            break
        step = f / df
        y -= step
        if abs(step) < 1e-9:
            break
    return max(y * y, 0.0)


def _brake(v: float, accel: float, jerk: float) -> float:
    """``braking_distance_m`` without its input checks (the planner's hot path)."""
    t1 = accel / jerk
    v1 = v - accel * t1 / 2.0
    if v1 > 0.0:
        return v * t1 - jerk * t1 * t1 * t1 / 6.0 + v1 * v1 / (2.0 * accel)
    if v <= 0.0:
        return 0.0
    return 2.0 / 3.0 * v * math.sqrt(2.0 * v / jerk)


def overrun(
    gs: Iterable[Gap], velocity: Vec2, params: BehaviourParams, latency_s: float = LATENCY_S
) -> Gap | None:
    """The gap this UAV's own velocity already closes too fast to stop inside, if any
    (the worst one); ``latency_s`` 0 asks whether even braking at once comes too late."""
    vx, vy = velocity
    a = params.max_accel_mps2
    j = params.jerk_mps3
    worst: Gap | None = None
    worst_excess = 0.0
    for g in gs:
        s = vx * g.ux + vy * g.uy
        if s <= 0.0:
            continue
        # Stopping from s needs more than the share: by how much (in metres).
        excess = _brake(s, a, j) + s * latency_s - g.allowed_m
        if excess > worst_excess:
            worst = g
            worst_excess = excess
    return worst


def guard(
    direction: Vec2,
    speed_mps: float,
    step_m: float,
    gs: list[Gap],
    params: BehaviourParams,
    velocity: Vec2 = (0.0, 0.0),
    forward: Vec2 | None = None,
) -> Guard:
    """Bound ``direction``'s speed and step by the gaps; turn further right if blocked.

    When the UAV's own ``velocity`` already closes on a gap faster than it could stop
    inside its share, the answer is to brake: step 0 (hold where it is), least speed.
    ``forward`` (a flock's goal direction, SPEC §5.5) rules out turns against it.
    """
    if not gs or (direction[0] == 0.0 and direction[1] == 0.0):
        return Guard(direction, speed_mps, step_m, None, 0.0, math.inf)
    hit = overrun(gs, velocity, params)
    if hit is not None:
        # Braking now is what still stops it inside its share: brake, hold here.
        return Guard(direction, 0.0, 0.0, hit.id, 0.0, 0.0)
    vmax = params.max_speed_mps
    accept = ACCEPT_SPEED_SHARE * vmax
    if accept > speed_mps:
        accept = speed_mps
    free0, who0 = free_distance(gs, direction)
    v0 = min(speed_mps, stop_speed(free0, params))
    best = Guard(direction, v0, min(step_m, free0), who0, 0.0, free0)
    if v0 >= accept:
        return best
    n_steps = int(MAX_EXTRA_TURN_DEG // TURN_STEP_DEG)
    for k in range(1, n_steps + 1):
        turn = k * TURN_STEP_DEG
        d = rot_right(direction, math.radians(turn))
        if forward is not None and d[0] * forward[0] + d[1] * forward[1] < 0.0:
            break  # further right only turns further back
        free, who = free_distance(gs, d)
        v = min(speed_mps, stop_speed(free, params))
        if v >= accept:
            return Guard(d, v, min(step_m, free), who, turn, free)
        if v > best.speed_mps + 1e-9:
            best = Guard(d, v, min(step_m, free), who, turn, free)
    return best
