"""``swarm-agent sitl SCENARIO.toml --out DIR [--autopilot sim|px4|ardupilot]``:
fly a scenario in real time, every UAV an agent process on its own autopilot process.

Exit 0 when the run completed (whatever the metrics say), 1 when it could not be
carried out, 2 on bad input. More in docs/modules.md."""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import signal
import sys
from collections.abc import Coroutine
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_agent.cli import UsageError

if TYPE_CHECKING:
    from swarm_agent.sitl.harness import SitlRun


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "sitl",
        help="run a scenario with real agent and autopilot processes (SITL)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", type=Path, help="scenario file (TOML, SPEC §10)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--autopilot",
        choices=("sim", "px4", "ardupilot"),
        default="sim",
        help="swarm-agent autopilot-sim (default), PX4 SITL with SIH, or ArduCopter SITL",
    )
    p.add_argument(
        "--px4-build",
        type=Path,
        help="PX4 build directory with bin/px4 (default: $SWARM_AGENT_PX4_BUILD or "
        "~/PX4-Autopilot/build/px4_sitl_default)",
    )
    p.add_argument(
        "--ardupilot-build",
        type=Path,
        help="ArduPilot tree with build/sitl/bin/arducopter (default: "
        "$SWARM_AGENT_ARDUPILOT_BUILD or ~/ardupilot)",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="take off and land at 3 m/s (saves wall time; the mission is unchanged)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="autopilot parameter (PX4 or ArduPilot name) for every autopilot (repeatable)",
    )
    p.add_argument("--seed", type=int, default=0, help="recorded in metrics.json")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--start-timeout",
        type=float,
        default=120.0,
        metavar="S",
        help="how long the agents may take to hover at their starts (default 120 s)",
    )
    p.set_defaults(func=run)


def _params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip() or not math.isfinite(number):
            raise UsageError(f"--param: expected NAME=VALUE with a number, got {item!r}")
        out[name.strip()] = number
    return out


def run(args: argparse.Namespace) -> int:
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.sitl.harness import SitlError, SitlOptions, kill_all, run_sitl

    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0 (got {args.seed})")
    if not (math.isfinite(args.start_timeout) and args.start_timeout > 0):
        raise UsageError(f"--start-timeout must be > 0 s (got {args.start_timeout})")
    params = _params(args.param)
    if args.autopilot == "sim" and params:
        from swarm_agent.sitl.autopilot_sim import check_params

        try:
            check_params(params)
        except ValueError as exc:
            raise UsageError(f"--param: {exc}") from None
    if args.px4_build is not None and args.autopilot != "px4":
        raise UsageError("--px4-build needs --autopilot px4")
    if args.ardupilot_build is not None and args.autopilot != "ardupilot":
        raise UsageError("--ardupilot-build needs --autopilot ardupilot")
    if args.autopilot == "px4":
        from swarm_agent.sitl.px4 import px4_unavailable_reason

        reason = px4_unavailable_reason(args.px4_build)
        if reason is not None:
            raise UsageError(reason)
    if args.autopilot == "ardupilot":
        from swarm_agent.sitl.ardupilot import ardupilot_unavailable_reason

        reason = ardupilot_unavailable_reason(args.ardupilot_build)
        if reason is not None:
            raise UsageError(reason)
    scenario = load_scenario(args.scenario)
    for w in scenario.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    options = SitlOptions(
        autopilot=args.autopilot,
        px4_build=args.px4_build,
        ardupilot_build=args.ardupilot_build,
        autopilot_params=params,
        fast=args.fast,
        seed=args.seed,
        figures=not args.no_figures,
        start_timeout_s=args.start_timeout,
    )
    try:
        result = asyncio.run(_run(run_sitl(scenario, args.out, options)))
    except SitlError as exc:
        print(f"swarm-agent sitl: {exc}", file=sys.stderr)
        return 1
    except asyncio.CancelledError:
        print("swarm-agent sitl: terminated; every process stopped", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        kill_all()  # anything a second Ctrl-C left behind
    m = result.metrics
    summary = {
        k: m.get(k)
        for k in (
            "scenario",
            "autopilot",
            "all_reached",
            "min_distance_m",
            "safety_violations",
            "timed_out",
            "alarms",
            "duration_s",
            "wall_s",
        )
    }
    summary["setpoint_hz"] = {
        u: (s or {}).get("rate_hz") for u, s in m.get("setpoint_stats", {}).items()
    }
    summary["setpoint_p99_ms"] = {
        u: (s or {}).get("interval_p99_ms") for u, s in m.get("setpoint_stats", {}).items()
    }
    summary["agent_cpu_s"] = m.get("agent_cpu_s")
    if m.get("autopilot_faults"):
        summary["autopilot_faults"] = m["autopilot_faults"]
    print(json.dumps(summary))
    return 0


async def _run(job: Coroutine[Any, Any, SitlRun]) -> SitlRun:
    """``job`` with SIGTERM handled as Ctrl-C is: cancel it, so the harness stops the
    processes in order before we exit."""
    task = asyncio.current_task()
    assert task is not None
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGTERM, task.cancel)
    try:
        return await job
    finally:
        loop.remove_signal_handler(signal.SIGTERM)
