"""Planner speed: median and p99 time per ``decide`` call for 1, 10, 100, 1000 neighbours.

Scene: this UAV flies in flock 1 towards a goal 100 m north; a fifth of the neighbours
are flock members placed 3–12 m around it, the rest belong to other flocks or none
and are spread uniformly over a 30 m disc (so about a quarter of them are inside the
15 m avoidance radius and take part in the maths). Targets: p99 ≤ 100 µs at 10
neighbours, ≤ 1000 µs at 1000.
"""

from __future__ import annotations

import math
import random
import statistics
import time

from swarm_agent.core.neighbours import NeighbourEstimate, OwnState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import decide

COUNTS = (1, 10, 100, 1000)
SCENES = 20
CALLS_PER_SCENE = 100


def make_scene(
    rng: random.Random, count: int
) -> tuple[OwnState, tuple[float, float], list[NeighbourEstimate]]:
    """A random scene around the origin with ``count`` neighbours."""
    own = OwnState(id=0, position_ne=(0.0, 0.0), velocity_ne=(2.0, 0.0), flock=1, gps_hacc_m=1.0)
    neighbours = []
    for i in range(count):
        member = i % 5 == 0
        if member:
            r = rng.uniform(3.0, 12.0)
        else:
            r = 30.0 * math.sqrt(rng.random())
        a = rng.uniform(0.0, 2.0 * math.pi)
        q = (r * math.cos(a), r * math.sin(a))
        w = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
        est = (q[0] + w[0] * 0.5, q[1] + w[1] * 0.5)
        me = (1.0, 0.0)
        off = (me[0] - est[0], me[1] - est[1])
        neighbours.append(
            NeighbourEstimate(
                id=i + 1,
                flock=1 if member else rng.choice((0, 2, 3)),
                position_ne=q,
                velocity_ne=w,
                estimated_position_ne=est,
                offset_ne=off,
                distance_m=math.hypot(*off),
                goal_ne=(100.0, 0.0) if member else None,
                gps_hacc_m=1.0,
                age_s=rng.uniform(0.0, 1.0),
            )
        )
    return own, (100.0, 0.0), neighbours


def _p99(samples: list[float]) -> float:
    s = sorted(samples)
    return s[min(len(s) - 1, math.ceil(0.99 * len(s)) - 1)]


def measure(count: int, rng: random.Random) -> tuple[float, float, float, float]:
    """(median, p99) wall-clock and (median, p99) CPU time, in microseconds per decision.

    Wall clock (perf_counter) includes time lost to other processes on a busy machine;
    CPU time (process_time) does not.
    """
    params = BehaviourParams()
    wall: list[float] = []
    cpu: list[float] = []
    for _ in range(SCENES):
        own, goal, nbs = make_scene(rng, count)
        decide(own, goal, nbs, params, 0.0)  # warm-up
        for k in range(CALLS_PER_SCENE):
            c0 = time.process_time()
            t0 = time.perf_counter()
            decide(own, goal, nbs, params, float(k))
            t1 = time.perf_counter()
            c1 = time.process_time()
            wall.append((t1 - t0) * 1e6)
            cpu.append((c1 - c0) * 1e6)
    return statistics.median(wall), _p99(wall), statistics.median(cpu), _p99(cpu)


def main() -> None:
    """Print the table."""
    rng = random.Random(1)
    print(
        f"{'neighbours':>10} {'median µs':>10} {'p99 µs':>10} "
        f"{'cpu median µs':>14} {'cpu p99 µs':>11}"
    )
    p99s: dict[int, tuple[float, float]] = {}
    for count in COUNTS:
        med, p99, cmed, cp99 = measure(count, rng)
        p99s[count] = (p99, cp99)
        print(f"{count:>10} {med:>10.1f} {p99:>10.1f} {cmed:>14.1f} {cp99:>11.1f}")
    print(
        f"p99(1000)/p99(10) = {p99s[1000][0] / p99s[10][0]:.1f} wall clock, "
        f"{p99s[1000][1] / p99s[10][1]:.1f} CPU time"
    )


if __name__ == "__main__":
    main()
