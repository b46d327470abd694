"""A neighbour estimate as the planner's tests need it: the neighbour at ``pos`` seen from
``me``, dead-reckoned nowhere (its next-message estimate is where it is)."""

from __future__ import annotations

import math

from swarm_agent.core.neighbours import NeighbourEstimate, Vec2


def estimate(
    id: int,
    pos: Vec2,
    me: Vec2 = (0.0, 0.0),
    *,
    vel: Vec2 = (0.0, 0.0),
    hacc: float = 1.0,
    age: float = 0.0,
    goal: Vec2 | None = None,
    state: int = 3,
    flock: int = 0,
) -> NeighbourEstimate:
    off = (me[0] - pos[0], me[1] - pos[1])
    return NeighbourEstimate(
        id=id,
        flock=flock,
        position_ne=pos,
        velocity_ne=vel,
        estimated_position_ne=pos,
        offset_ne=off,
        distance_m=math.hypot(*off),
        goal_ne=goal,
        gps_hacc_m=hacc,
        age_s=age,
        mission_state=state,
    )
