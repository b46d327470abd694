"""``swarm-agent sim SCENARIO.toml --out DIR [--seed N] [--realtime]``: the built-in
simulator (SPEC §10). Exit 0 when the run completed, whatever the metrics say;
2 with a message naming file, UAV and field on a bad scenario."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from swarm_agent.cli import UsageError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sim", help="run a scenario in the built-in simulator")
    p.add_argument("scenario", type=Path, help="scenario file (TOML, SPEC §10)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--realtime", action="store_true", help="run at wall-clock speed")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--logs", action="store_true", help="also write each agent's JSON-lines log")
    p.add_argument("--no-replay", action="store_true", help="skip the animated replay.html")
    p.add_argument("--web", metavar="HOST:PORT", help="with --realtime: serve the live page there")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.experiments.runner import run_scenario

    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0 (got {args.seed})")
    scenario = load_scenario(args.scenario)
    for w in scenario.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    observer = None
    if args.web is not None:
        if not args.realtime:
            raise UsageError("--web needs --realtime (in virtual time the flight is over at once)")
        from swarm_agent.watch.live_sim import web_observer

        try:
            observer = web_observer(args.web, scenario)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    t0 = time.perf_counter()
    metrics = run_scenario(
        scenario,
        args.seed,
        args.out,
        figures=not args.no_figures,
        realtime=args.realtime,
        logs=args.logs,
        replay=not args.no_replay,
        observer=observer,
    )
    wall = time.perf_counter() - t0
    summary = {
        k: metrics[k]
        for k in ("scenario", "seed", "all_reached", "min_distance_m", "safety_violations")
    }
    summary["wall_s"] = round(wall, 2)
    summary["simulated_s"] = metrics.get("simulated_s")
    print(json.dumps(summary))
    return 0
