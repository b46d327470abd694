"""``swarm-agent demo``: the main job on a fresh machine — fly the ca4 crossing
(4 UAVs, 2 m/s, reaction distance 10 m) in the built-in simulator and say where
the figures and metrics are."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "ca4.toml"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="fly the ca4 crossing in the simulator and print the results")
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--out", type=Path, default=Path("out/demo"))
    p.add_argument("--seed", type=int, default=1)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_agent.cli.distances import distance_table_text
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.experiments.runner import run_scenario

    print(distance_table_text())
    print()
    t0 = time.perf_counter()
    metrics = run_scenario(
        load_scenario(args.scenario), args.seed, args.out, figures=True, replay=True
    )
    wall = time.perf_counter() - t0
    out = args.out.resolve()
    print(f"Simulated {metrics['scenario']} (seed {metrics['seed']}) in {wall:.1f} s wall time")
    print(f"  all reached goal: {metrics['all_reached']}")
    print(f"  min distance:     {metrics['min_distance_m']:.2f} m")
    print(f"  safety violations: {metrics['safety_violations']}")
    for u in metrics["uavs"]:
        mt = u["mission_time_s"]
        mts = f"{mt:.2f} s" if mt is not None else "-"
        print(f"  uav {u['id']}: mission time {mts}, path {u['path_length_m']:.1f} m")
    print(f"Metrics:    {out / 'metrics.json'}")
    print(f"Trajectory: {out / 'trajectory.csv'}")
    for png in sorted(out.glob("*.png")):
        print(f"Figure:     {png}")
    print(f"Replay:     {out / 'replay.html'} (animated; opens offline in a browser)")
    return 0
