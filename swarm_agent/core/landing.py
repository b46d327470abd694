"""Self-organised landing at a shared goal (issue #19, behaviour key ``landing = "pads"``).
Pure: no clock, no I/O.

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from functools import lru_cache
from typing import NamedTuple

from swarm_agent.core.neighbours import Vec2
from swarm_agent.core.params import BehaviourParams

__all__ = [
    "MAX_RINGS",
    "PAD_SPACING_SHARE",
    "AreaMemory",
    "PadAssignment",
    "area_radius_m",
    "areas",
    "assign",
    "pad_spacing_m",
    "pads",
]

#: Pad spacing as a multiple of the safety distance. Two UAVs hovering over neighbouring
#: pads must be further apart than the crowd guard's margin (safety distance + 3σ of the
#: GPS error of the distance ≈ 8 m at the defaults) plus the goal tolerance, or the guard
#: keeps the second one out; 2 × 5 m = 10 m leaves that, and the pads stay ≥ the safety
#: distance apart for any safety distance (the share is ≥ 1).
PAD_SPACING_SHARE = 2.0
#: Hexagonal rings around the centre: 1 + 6 + 12 + 18 = 37 pads.
MAX_RINGS = 3


def area_radius_m(params: BehaviourParams) -> float:
    """Goals closer than this share a landing area: the safety distance plus the reaction
    distance (two UAVs hovering on such goals are in each other's reaction zone)."""
    return params.safety_distance_m + params.reaction_distance_m


def pad_spacing_m(params: BehaviourParams) -> float:
    """Distance between neighbouring pads: ``PAD_SPACING_SHARE`` × the safety distance."""
    return PAD_SPACING_SHARE * params.safety_distance_m


@lru_cache(maxsize=64)
def _offsets(spacing: float, rings: int) -> tuple[Vec2, ...]:
    out: list[Vec2] = [(0.0, 0.0)]
    corners = [
        (math.cos(math.radians(60.0 * c)), math.sin(math.radians(60.0 * c))) for c in range(7)
    ]
    for k in range(1, rings + 1):
        for c in range(6):  # clockwise from north: north is +x, east +y
            ax, ay = corners[c]
            bx, by = corners[c + 1]
            for s in range(k):
                f = s / k
                out.append(
                    (
                        spacing * k * (ax + (bx - ax) * f),
                        spacing * k * (ay + (by - ay) * f),
                    )
                )
    return tuple(out)


def pads(centre: Vec2, params: BehaviourParams, rings: int = MAX_RINGS) -> tuple[Vec2, ...]:
    """The pads of the area around ``centre`` (north, east): the centre first, then ring
    after ring, each clockwise from north; neighbours are ``pad_spacing_m`` apart."""
    cx, cy = centre
    return tuple((cx + ox, cy + oy) for ox, oy in _offsets(pad_spacing_m(params), rings))


class PadAssignment(NamedTuple):
    """Where one UAV of a landing area lands, and why."""

    centre: Vec2
    """The area's centre: the goal of its lowest id."""
    pad: Vec2
    pad_index: int
    """Index of ``pad`` in :func:`pads` (0: the centre)."""
    rank: int
    """Place of the UAV among ``members`` (0: the lowest id)."""
    members: tuple[int, ...]
    """The ids that land in the area, ascending."""
    shared_with: int | None
    """A lower id that lands on the same pad first (more UAVs than pads), or None."""
    pads_by_id: Mapping[int, Vec2]
    """Every member's pad, as every member computes it."""


def assign(
    own_id: int,
    own_goal: Vec2,
    known: Mapping[int, Vec2],
    params: BehaviourParams,
    rings: int = MAX_RINGS,
) -> PadAssignment:
    """The pad of ``own_id`` whose goal is ``own_goal``, from the goals ``known`` of the
    other UAVs (id → announced goal; the order does not matter).

    The area: the UAVs whose goal is within :func:`area_radius_m` of the goal of the
    lowest id whose goal is within that radius of ``own_goal``; alone, the UAV lands on
    the centre, its own goal.
    """
    radius = area_radius_m(params)
    goals = {i: g for i, g in known.items() if i != own_id}
    goals[own_id] = own_goal
    near = [i for i, g in goals.items() if math.dist(g, own_goal) <= radius]
    centre = goals[min(near)]
    members = tuple(sorted(i for i, g in goals.items() if math.dist(g, centre) <= radius))
    if own_id not in members:  # own goal beyond the radius of that centre (a chain)
        centre = own_goal
        members = (own_id,)
    field = pads(centre, params, rings)
    n = len(field)
    by_id = {m: field[r % n] for r, m in enumerate(members)}
    rank = members.index(own_id)
    shared = members[rank - n] if rank >= n else None
    return PadAssignment(centre, by_id[own_id], rank % n, rank, members, shared, by_id)


class AreaMemory:
    """The ids (and their latest goals) this UAV has heard announce a goal in its landing
    area. Ids are only ever added: one that landed (and fell silent) keeps its pad."""

    def __init__(self) -> None:
        self._goals: dict[int, Vec2] = {}

    def update(
        self, heard: Iterable[tuple[int, Vec2 | None]], own_goal: Vec2, radius: float
    ) -> None:
        """Learn from ``heard`` (id, announced goal) pairs; goals farther than
        ``radius`` from ``own_goal`` are not this area's (a known id keeps its last)."""
        for i, g in heard:
            if g is not None and math.dist(g, own_goal) <= radius:
                self._goals[i] = g

    @property
    def goals(self) -> Mapping[int, Vec2]:
        return self._goals


def areas(goals: Mapping[int, Vec2], radius: float) -> list[tuple[Vec2, tuple[int, ...]]]:
    """Landing areas of several UAVs (id → final goal), for the metrics: in ascending id
    order, an id not yet placed opens an area centred on its goal, and every unplaced id
    whose goal is within ``radius`` of it joins. Only areas of two or more UAVs."""
    left = dict(sorted(goals.items()))
    out: list[tuple[Vec2, tuple[int, ...]]] = []
    while left:
        first = next(iter(left))
        centre = left[first]
        members = tuple(i for i, g in left.items() if math.dist(g, centre) <= radius)
        for i in members:
            del left[i]
        if len(members) >= 2:
            out.append((centre, members))
    return out
