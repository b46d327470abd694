"""The planners a UAV can fly with, by the behaviour key ``planner`` (issue #15):
``force-torque`` (the seed's, the default), ``orca`` and ``potential-field``.

More in docs/modules.md."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState, Vec2
from swarm_agent.core.params import PLANNER_NAMES, BehaviourParams
from swarm_agent.core.planner import Decision, decide
from swarm_agent.core.planners.orca import decide_orca
from swarm_agent.core.planners.potential_field import decide_potential_field

__all__ = ["PLANNERS", "PLANNER_NAMES", "Planner", "plan"]

Planner = Callable[[OwnState, Vec2, Sequence[NeighbourEstimate], BehaviourParams, float], Decision]


def _force_torque(
    own: OwnState,
    goal_ne: Vec2,
    neighbours: Sequence[NeighbourEstimate],
    params: BehaviourParams,
    now: float,
) -> Decision:
    return decide(own, goal_ne, neighbours, params, now)


#: Behaviour key value → planner.
PLANNERS: Mapping[str, Planner] = {
    "force-torque": _force_torque,
    "orca": decide_orca,
    "potential-field": decide_potential_field,
}
assert tuple(PLANNERS) == PLANNER_NAMES


def plan(
    own: OwnState,
    goal_ne: Vec2,
    neighbours: Sequence[NeighbourEstimate],
    params: BehaviourParams,
    now: float,
) -> Decision:
    """One step of the planner ``params.planner`` names."""
    return PLANNERS[params.planner](own, goal_ne, neighbours, params, now)
