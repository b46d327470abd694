"""Dynamic flocks (issue #19, SPEC §5.9): a UAV without a flock of its own joins nearby
UAVs whose straight paths stay together for long enough, and leaves at its fork. Pure."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from swarm_agent.core.neighbours import NeighbourEstimate, Vec2
from swarm_agent.core.params import BehaviourParams

__all__ = [
    "DYNAMIC_FLOCK_BASE",
    "DynamicFlock",
    "FlockUpdate",
    "dynamic_flock_id",
    "is_dynamic",
    "shared_stretch_m",
]

#: Flock numbers from this one up are dynamic: ``DYNAMIC_FLOCK_BASE | id`` of the UAV
#: whose id names the flock (the lowest of the UAVs that formed it). Fixed flocks of the
#: profiles are numbered below it.
DYNAMIC_FLOCK_BASE = 0x8000
#: Mission state values (``MissionState``) as broadcast: FLYING, the only state in which
#: a UAV is a partner for a flock.
_FLYING = 3
#: A member that left, or that this UAV left, is not avoided while the two separate for
#: up to this long (s) — the clean leave; closing again, or nearer than the minimum flock
#: distance, it is a neighbour like any other at once.
COURTESY_S = 10.0
#: After leaving a flock, this UAV does not join that flock number again for this long (s).
REJOIN_BLOCK_S = 30.0
#: A member stays while a member on its way is within this many max flock distances (a
#: dynamic flock does not wait for members behind, so under loss it strings out).
STAY_NEAR_SHARE = 2.0
#: A member stays while a member's goal lies within this share of the joining angle.
LEAVE_ANGLE_SHARE = 1.5


def is_dynamic(flock: int) -> bool:
    """A flock number that names a dynamic flock."""
    return flock >= DYNAMIC_FLOCK_BASE


def dynamic_flock_id(uav_id: int) -> int:
    """The dynamic flock number named by ``uav_id``."""
    if not 0 < uav_id < DYNAMIC_FLOCK_BASE:
        raise ValueError(f"dynamic flocks need a UAV id in 1..{DYNAMIC_FLOCK_BASE - 1}")
    return DYNAMIC_FLOCK_BASE | uav_id


def _leader(flock: int) -> int:
    return flock & (DYNAMIC_FLOCK_BASE - 1)


def _to_way(q: Vec2, a: Vec2, b: Vec2) -> float:
    """Distance from ``q`` to the way of a UAV at ``a`` flying to ``b``: the line through
    them up to ``b`` (behind ``a`` too — the way it came along, where a member behind it
    flies)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    ll = dx * dx + dy * dy
    t = 0.0 if ll < 1e-12 else ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / ll
    t = 1.0 if t > 1.0 else t
    return math.hypot(q[0] - a[0] - t * dx, q[1] - a[1] - t * dy)


def shared_stretch_m(
    p_i: Vec2, g_i: Vec2, p_j: Vec2, g_j: Vec2, radius_m: float, near_m: float | None = None
) -> float:
    """How far along my way (``p_i`` straight to ``g_i``) I stay within ``radius_m`` of
    the other's way (``p_j`` straight to ``g_j``), from here on: 0 when we are farther
    apart than that now, at most my remaining leg. Ways, not instants: a member a few
    metres ahead or behind on the same way shares all of it. ``near_m`` (default
    ``radius_m``): farther apart than this now, nothing is shared."""
    if math.dist(p_i, p_j) > (radius_m if near_m is None else near_m):
        return 0.0
    leg = math.dist(p_i, g_i)
    if leg < 1e-9:
        return 0.0
    ux, uy = (g_i[0] - p_i[0]) / leg, (g_i[1] - p_i[1]) / leg

    def off(s: float) -> float:
        return _to_way((p_i[0] + s * ux, p_i[1] + s * uy), p_j, g_j)

    if off(0.0) > radius_m:
        return 0.0
    if off(leg) <= radius_m:
        return leg
    lo, hi = 0.0, leg  # off is convex along a line: one crossing in between
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if off(mid) <= radius_m:
            lo = mid
        else:
            hi = mid
        if hi - lo < 0.01:
            break
    return lo


def _heading_ok(p_i: Vec2, g_i: Vec2, p_j: Vec2, g_j: Vec2, max_deg: float) -> bool:
    dix, diy = g_i[0] - p_i[0], g_i[1] - p_i[1]
    djx, djy = g_j[0] - p_j[0], g_j[1] - p_j[1]
    n = math.hypot(dix, diy) * math.hypot(djx, djy)
    if n < 1e-12:
        return False
    return (dix * djx + diy * djy) / n >= math.cos(math.radians(max_deg))


def _within_size(
    own_id: int, members: Sequence[NeighbourEstimate], params: BehaviourParams
) -> bool:
    """Whether ``own_id`` is among the ``flock_size_max`` lowest ids of the flock (itself
    and ``members``): the order every member derives alike, so a flock that grew too big
    sheds its highest ids and none of the rest."""
    lower = sum(1 for nb in members if nb.id < own_id)
    return lower + 1 <= params.flock_size_max


@dataclass(frozen=True, slots=True)
class FlockUpdate:
    """What the UAV flies with after one update."""

    announce: int
    """The flock number to broadcast (0: none; a proposal before anyone confirms it)."""
    flock: int
    """The flock number to plan with: ``announce`` once a member announces it too, else 0."""
    excluded: frozenset[int]
    """Former members not avoided now (separating, within ``COURTESY_S``)."""
    notes: tuple[tuple[str, dict[str, Any]], ...] = ()
    """(event, fields) for the decision log: joins, leaves and why."""
    mates: frozenset[int] = frozenset()
    """Who is flown with under the flock rules now: members and excluded former members."""


@dataclass(slots=True)
class DynamicFlock:
    """One UAV's flock membership under ``flocking = "dynamic"``, decided from what its
    neighbours broadcast: no controller, the lowest id of a group names its flock."""

    uav_id: int
    announce: int = 0
    confirmed: bool = False
    _members: set[int] = field(default_factory=set)
    _former: dict[int, float] = field(default_factory=dict)
    _blocked: dict[int, float] = field(default_factory=dict)

    def update(
        self,
        now: float,
        position: Vec2,
        velocity: Vec2,
        goal: Vec2,
        neighbours: Sequence[NeighbourEstimate],
        params: BehaviourParams,
    ) -> FlockUpdate:
        """Join, stay or leave at ``now`` (rules: docs/decisions.md, #19 dynamic flocks)."""
        notes: list[tuple[str, dict[str, Any]]] = []
        way = _Way(position, goal, params.max_flock_distance_m)
        if self.confirmed:
            self._stay_or_leave(now, way, neighbours, params, notes)
        if not self.confirmed:
            self._propose_or_join(now, way, neighbours, params, notes)
        excluded = self._not_avoided(now, velocity, neighbours, params)
        for k in [k for k, t in self._blocked.items() if now - t >= REJOIN_BLOCK_S]:
            del self._blocked[k]
        mates = excluded | self._members if self.confirmed else excluded
        return FlockUpdate(
            self.announce,
            self.announce if self.confirmed else 0,
            frozenset(excluded),
            tuple(notes),
            frozenset(mates),
        )

    def _stay_or_leave(
        self,
        now: float,
        way: _Way,
        neighbours: Sequence[NeighbourEstimate],
        params: BehaviourParams,
        notes: list[tuple[str, dict[str, Any]]],
    ) -> None:
        """A member stays until its way turns off, its goal is near, no member is heard
        any more, or the flock is too big for it."""
        radius = way.radius
        members = [nb for nb in neighbours if nb.flock == self.announce]
        angle = LEAVE_ANGLE_SHARE * params.flock_join_angle_deg
        near = STAY_NEAR_SHARE * radius  # a flock strung out along its way holds
        stay = max((way.shared(nb, angle, near) for nb in members), default=0.0)
        why = ""
        if not _within_size(self.uav_id, members, params):
            why = f"flock full: more than {params.flock_size_max:g} with lower ids"
        elif math.dist(way.position, way.goal) <= radius:
            why = "its goal is near: it flies in alone"
        elif not members:
            why = "no member heard"
        elif stay < radius:
            why = f"its way turns off (shared {stay:.1f} m < {radius:.1f} m)"
        if not why:
            ids = {nb.id for nb in members}
            for m in self._members - ids:
                self._former[m] = now  # it left
            self._members = ids
            return
        notes.append(("flock_leave", {"flock": self.announce, "reason": why}))
        for m in self._members:
            self._former[m] = now
        self._blocked[self.announce] = now
        self.announce = 0
        self.confirmed = False
        self._members = set()

    def _propose_or_join(
        self,
        now: float,
        way: _Way,
        neighbours: Sequence[NeighbourEstimate],
        params: BehaviourParams,
        notes: list[tuple[str, dict[str, Any]]],
    ) -> None:
        """Without a flock: propose the flock of the partner with the lowest id (its
        flock's, if it has one), re-chosen every tick; join once somebody announces it."""
        by_flock: dict[int, list[NeighbourEstimate]] = {}
        for nb in neighbours:
            by_flock.setdefault(nb.flock, []).append(nb)
        best: tuple[int, float] | None = None  # (flock, shared)
        for nb in neighbours:
            s = way.shared(nb, params.flock_join_angle_deg, way.radius)
            if s < params.join_shared_m:
                continue
            f = nb.flock if nb.flock else dynamic_flock_id(min(nb.id, self.uav_id))
            if now - self._blocked.get(f, -math.inf) < REJOIN_BLOCK_S:
                continue
            if nb.flock and not _within_size(self.uav_id, by_flock.get(nb.flock, []), params):
                continue  # full: the street takes no more
            if best is None or _leader(f) < _leader(best[0]):
                best = (f, s)
        old = self.announce
        self.announce = 0 if best is None else best[0]
        if best is None:
            return
        why = f"shares {best[1]:.1f} m of its way"
        if self.announce != old:
            notes.append(("flock_propose", {"flock": self.announce, "reason": why}))
        members = by_flock.get(self.announce, [])
        if members and not _within_size(self.uav_id, members, params):
            self._blocked[self.announce] = now
            notes.append(("flock_full", {"flock": self.announce}))
            self.announce = 0
            return
        if members:
            self.confirmed = True
            self._members = {nb.id for nb in members}
            notes.append(
                (
                    "flock_join",
                    {"flock": self.announce, "members": sorted(self._members), "reason": why},
                )
            )

    def _not_avoided(
        self,
        now: float,
        velocity: Vec2,
        neighbours: Sequence[NeighbourEstimate],
        params: BehaviourParams,
    ) -> set[int]:
        """Former members not avoided now: the two separate, for a while (a clean leave)."""
        excluded: set[int] = set()
        vx, vy = velocity
        for nb in neighbours:
            t = self._former.get(nb.id)
            if t is None:
                continue
            if now - t > COURTESY_S or (self.announce and nb.flock == self.announce):
                del self._former[nb.id]
                continue
            ox, oy = nb.offset_ne  # from it to me
            wx, wy = nb.velocity_ne
            separating = ox * (vx - wx) + oy * (vy - wy) >= 0.0
            if separating and nb.distance_m > params.min_flock_distance_m:
                excluded.add(nb.id)
        return excluded


@dataclass(frozen=True, slots=True)
class _Way:
    """This UAV's way: where it is, where it goes, the flock's radius."""

    position: Vec2
    goal: Vec2
    radius: float

    def shared(self, nb: NeighbourEstimate, angle_deg: float, near: float) -> float:
        """The stretch of its way ``nb`` shares with mine (0: not a partner)."""
        if nb.mission_state != _FLYING or nb.goal_ne is None:
            return 0.0
        if nb.flock != 0 and not is_dynamic(nb.flock):
            return 0.0  # a fixed flock of the profiles takes nobody in
        if not _heading_ok(self.position, self.goal, nb.position_ne, nb.goal_ne, angle_deg):
            return 0.0
        return shared_stretch_m(
            self.position, self.goal, nb.position_ne, nb.goal_ne, self.radius, near
        )
