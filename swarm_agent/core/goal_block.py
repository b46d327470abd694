"""A goal that is never free: another UAV hovers on it. Pure: positions and ``now`` in,
a verdict out. Imports ``core.neighbours`` and the standard library only.

Collision avoidance keeps every UAV of another flock outside the safety distance, so a
UAV whose goal lies within the safety distance of a UAV that does not move (it never
heard START, it holds at its own goal, its autopilot holds after a lost link) can never
reach it: the planner's right turns then take it round and round the hovering UAV for
as long as the battery lasts. ``GoalBlockWatch`` tells that case apart: the goal has
been *occupied* — a UAV of another flock (or any UAV, flying alone) within
``radius_m`` of the goal, slower than ``still_mps`` — without a break for ``after_s``,
while this UAV is not at the goal. The agent then reports ``goal_blocked`` and holds
or lands, as its profile says; when the occupant leaves, the watch says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from swarm_agent.core.neighbours import NeighbourEstimate, Vec2

#: A neighbour slower than this counts as not moving, m/s. Lenient on purpose: the
#: reported velocity of a hovering UAV carries GPS noise (±0.42 m/s, 2σ, in the
#: simulator's model), and what shows that it stays is that it is still inside the
#: radius ``after_s`` later — a UAV crossing the goal at cruise speed is out in seconds.
STILL_MPS = 1.0


@dataclass(frozen=True, slots=True)
class GoalBlock:
    """A change of the verdict: the goal became blocked, or free again."""

    kind: Literal["blocked", "cleared"]
    blocker_id: int | None
    """The occupant (the nearest to the goal) when blocked."""
    blocker_distance_m: float | None
    """Its distance from the goal (None when cleared)."""
    occupied_s: float
    """How long the goal had been occupied."""


class GoalBlockWatch:
    """Watches one UAV's goal; ``update`` once per planner tick."""

    def __init__(self, after_s: float, radius_m: float, still_mps: float = STILL_MPS) -> None:
        if not (math.isfinite(after_s) and after_s > 0):
            raise ValueError(f"after_s must be finite and > 0, got {after_s}")
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m must be finite and > 0, got {radius_m}")
        if not still_mps >= 0:
            raise ValueError(f"still_mps must be >= 0, got {still_mps}")
        self.after_s = after_s
        self.radius_m = radius_m
        self.still_mps = still_mps
        self.blocked = False
        self.blocker_id: int | None = None
        self._since: float | None = None
        self._goal: Vec2 | None = None

    def occupant(
        self, goal_ne: Vec2, own_flock: int, neighbours: Sequence[NeighbourEstimate]
    ) -> tuple[int, float] | None:
        """The still neighbour nearest to the goal within ``radius_m``: (id, distance)."""
        best: tuple[int, float] | None = None
        for n in neighbours:
            if own_flock != 0 and n.flock == own_flock:
                continue  # flock members share the goal by design
            if math.hypot(n.velocity_ne[0], n.velocity_ne[1]) > self.still_mps:
                continue
            d = math.hypot(n.position_ne[0] - goal_ne[0], n.position_ne[1] - goal_ne[1])
            if d <= self.radius_m and (best is None or d < best[1]):
                best = (n.id, d)
        return best

    def update(
        self,
        now: float,
        goal_ne: Vec2,
        own_flock: int,
        neighbours: Sequence[NeighbourEstimate],
        arrived: bool,
    ) -> GoalBlock | None:
        """Feed one tick; a ``GoalBlock`` when the verdict changes, else None.

        ``arrived``: the planner says this UAV is at the goal (nothing is blocked then).
        """
        if goal_ne != self._goal:  # a new goal: start afresh
            self._goal = goal_ne
            self._since = None
            if self.blocked:
                return self._clear(now)
        occ = None if arrived else self.occupant(goal_ne, own_flock, neighbours)
        if occ is None:
            if self.blocked:
                return self._clear(now)
            self._since = None
            return None
        if self._since is None:
            self._since = now
        if not self.blocked and now - self._since >= self.after_s:
            self.blocked = True
            self.blocker_id = occ[0]
            return GoalBlock("blocked", occ[0], occ[1], now - self._since)
        return None

    def _clear(self, now: float) -> GoalBlock:
        occupied = now - self._since if self._since is not None else 0.0
        self.blocked = False
        blocker, self.blocker_id = self.blocker_id, None
        self._since = None
        return GoalBlock("cleared", blocker, None, occupied)
