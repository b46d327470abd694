"""A goal that is never free: another UAV hovers on it. Pure: positions and ``now`` in,
a verdict out. Imports ``core.neighbours`` and the standard library only.

More in docs/modules.md."""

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

    def __init__(
        self,
        after_s: float,
        radius_m: float,
        still_mps: float = STILL_MPS,
        watch_within_m: float = math.inf,
    ) -> None:
        if not (math.isfinite(after_s) and after_s > 0):
            raise ValueError(f"after_s must be finite and > 0, got {after_s}")
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m must be finite and > 0, got {radius_m}")
        if not still_mps >= 0:
            raise ValueError(f"still_mps must be >= 0, got {still_mps}")
        if not watch_within_m > 0:
            raise ValueError(f"watch_within_m must be > 0, got {watch_within_m}")
        self.watch_within_m = watch_within_m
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
        r2, v2 = self.radius_m**2, self.still_mps**2
        gn, ge = goal_ne
        for n in neighbours:
            dn, de = n.position_ne[0] - gn, n.position_ne[1] - ge
            d2 = dn * dn + de * de
            if d2 > r2 or (best is not None and d2 >= best[1] ** 2):
                continue
            if own_flock != 0 and n.flock == own_flock:
                continue  # flock members share the goal by design
            vn, ve = n.velocity_ne
            if vn * vn + ve * ve > v2:
                continue
            best = (n.id, math.sqrt(d2))
        return best

    def update(
        self,
        now: float,
        goal_ne: Vec2,
        own_flock: int,
        neighbours: Sequence[NeighbourEstimate],
        arrived: bool,
        goal_distance_m: float = 0.0,
    ) -> GoalBlock | None:
        """Feed one tick; a ``GoalBlock`` when the verdict changes, else None.

        ``arrived``: the planner says this UAV is at the goal (nothing is blocked then);
        ``goal_distance_m``: how far it is from it (beyond ``watch_within_m`` the watch
        rests).
        """
        if goal_ne != self._goal:  # a new goal: start afresh
            self._goal = goal_ne
            self._since = None
            if self.blocked:
                return self._clear(now)
        watching = not arrived and goal_distance_m <= self.watch_within_m
        occ = self.occupant(goal_ne, own_flock, neighbours) if watching else None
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
