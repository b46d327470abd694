"""Each planner's time per decision (issue #15): median and p99 for 1, 10, 100 and 1000
neighbours, through the dispatch the agent calls (``swarm_agent.core.planners.plan``).

Scene: this UAV flies alone towards a goal 100 m north among neighbours of no flock
spread uniformly over a 30 m disc around it (about a quarter inside the force/torque
planner's 15 m avoidance radius, most inside ORCA's 29 m neighbour distance, of which
it keeps the closest ``MAX_NEIGHBOURS``), moving at random up to 2 m/s, GPS 1σ 1 m.
Also, where ``pyrvo`` is installed, what one ORCA decision would cost through RVO2's
only entry point, a whole simulator (add every agent, step them all, read one velocity):
why the ORCA planner does its own linear programs (``swarm_agent.core.planners.orca``).
"""

from __future__ import annotations

import math
import random
import statistics
import time

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import PLANNER_NAMES, BehaviourParams
from swarm_agent.core.planners import plan
from swarm_agent.core.planners.orca import MAX_NEIGHBOURS, orca_setup

COUNTS = (1, 10, 100, 1000)
SCENES = 10
CALLS_PER_SCENE = 50


def make_scene(rng: random.Random, count: int) -> tuple[OwnState, list[NeighbourEstimate]]:
    own = OwnState(id=0, position_ne=(0.0, 0.0), velocity_ne=(2.0, 0.0), gps_hacc_m=1.0)
    nbs = []
    for i in range(count):
        r = 30.0 * math.sqrt(rng.random())
        a = rng.uniform(0.0, 2.0 * math.pi)
        q = (r * math.cos(a), r * math.sin(a))
        w = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
        est = (q[0] + w[0] * 0.5, q[1] + w[1] * 0.5)
        off = (1.0 - est[0], -est[1])
        nbs.append(
            NeighbourEstimate(
                id=i + 1,
                flock=0,
                position_ne=q,
                velocity_ne=w,
                estimated_position_ne=est,
                offset_ne=off,
                distance_m=math.hypot(*off),
                gps_hacc_m=1.0,
            )
        )
    return own, nbs


def _p99(samples: list[float]) -> float:
    s = sorted(samples)
    return s[min(len(s) - 1, math.ceil(0.99 * len(s)) - 1)]


def measure(planner: str, count: int, seed: int) -> tuple[float, float]:
    """(median, p99) CPU time per decision, µs."""
    rng = random.Random(seed)
    params = BehaviourParams(planner=planner)
    cpu: list[float] = []
    for _ in range(SCENES):
        own, nbs = make_scene(rng, count)
        plan(own, (100.0, 0.0), nbs, params, 0.0)  # warm-up
        for k in range(CALLS_PER_SCENE):
            c0 = time.process_time()
            plan(own, (100.0, 0.0), nbs, params, float(k))
            cpu.append((time.process_time() - c0) * 1e6)
    return statistics.median(cpu), _p99(cpu)


def measure_pyrvo(count: int, seed: int) -> tuple[float, float] | None:
    """One ORCA decision through a fresh pyrvo simulator of own + ``count`` agents."""
    try:
        import pyrvo
    except ImportError:
        return None
    rng = random.Random(seed)
    params = BehaviourParams(planner="orca")
    s = orca_setup(params, 1.0)
    cpu: list[float] = []
    for _ in range(SCENES):
        own, nbs = make_scene(rng, count)
        for _k in range(CALLS_PER_SCENE // 5):
            c0 = time.process_time()
            sim = pyrvo.RVOSimulator()
            sim.set_time_step(s.time_step_s)
            args = (s.neighbour_distance_m, MAX_NEIGHBOURS, s.time_horizon_s, s.time_horizon_s)
            sim.add_agent(own.position_ne, *args, s.radius_m, 2.0, own.velocity_ne)
            sim.set_agent_pref_velocity(0, (2.0, 0.0))
            for nb in nbs:
                sim.add_agent(nb.position_ne, *args, s.radius_m, 2.0, nb.velocity_ne)
            sim.do_step()
            sim.get_agent_velocity(0)
            cpu.append((time.process_time() - c0) * 1e6)
    return statistics.median(cpu), _p99(cpu)


def main() -> None:
    """Print the table: CPU time per decision (process_time: not the time lost to others)."""
    print(f"{'planner':>16} {'neighbours':>10} {'cpu median µs':>14} {'cpu p99 µs':>11}")
    for planner in PLANNER_NAMES:
        for count in COUNTS:
            med, p99 = measure(planner, count, seed=count)
            print(f"{planner:>16} {count:>10} {med:>14.1f} {p99:>11.1f}")
    for count in COUNTS:
        got = measure_pyrvo(count, seed=count)
        if got is None:
            print("(pyrvo not installed: no RVO2 comparison)")
            break
        print(f"{'pyrvo sim/step':>16} {count:>10} {got[0]:>14.1f} {got[1]:>11.1f}")


if __name__ == "__main__":
    main()
