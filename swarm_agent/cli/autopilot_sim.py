"""``swarm-agent autopilot-sim``: one simulated UAV presented as a MAVLink autopilot.

Runs until SIGINT/SIGTERM; with ``--connect udpout://127.0.0.1:14540`` an agent (or
QGroundControl) connects at ``udpin://0.0.0.0:14540``. More in docs/modules.md."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import signal
import sys
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "autopilot-sim",
        help="simulate one UAV as a MAVLink autopilot (for SITL without PX4)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--connect",
        required=True,
        help="MAVSDK connection URL to talk on, e.g. udpout://127.0.0.1:14540",
    )
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id (1..254)")
    parser.add_argument(
        "--origin", required=True, metavar="LAT,LON,ALT", help="mission origin (deg, deg, m AMSL)"
    )
    parser.add_argument(
        "--start", default="0,0", metavar="N,E", help="start (home) in metres from the origin"
    )
    parser.add_argument("--truth-log", type=Path, help="write ground truth as JSON lines here")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="PX4 parameter, e.g. MPC_LAND_SPEED=2 (repeatable)",
    )
    parser.add_argument(
        "--gps-hacc", type=float, default=0.7, help="reported GPS horizontal accuracy, m"
    )
    parser.add_argument(
        "--mode-report-delay",
        type=float,
        default=0.0,
        metavar="S",
        help="report a new flight mode in the heartbeat S seconds late (default 0)",
    )
    parser.add_argument(
        "--mavsdk-log",
        choices=("debug", "info", "warn", "error"),
        default="warn",
        help="lowest MAVSDK log level printed (stderr)",
    )
    parser.set_defaults(func=run)


def _floats(text: str, n: int, what: str) -> list[float]:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return values


def _params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise UsageError(f"--param: expected NAME=VALUE, got {item!r}")
    return out


def run(args: argparse.Namespace) -> int:
    from swarm_agent.core.geo import Origin
    from swarm_agent.sitl.autopilot_sim import AutopilotSim, SimConfig

    lat, lon, alt = _floats(args.origin, 3, "--origin")
    north, east = _floats(args.start, 2, "--start")
    try:
        config = SimConfig(
            connect=args.connect,
            sysid=args.sysid,
            origin=Origin(lat, lon, alt),
            start_ne=(north, east),
            truth_log=args.truth_log,
            params=_params(args.param),
            gps_hacc_m=args.gps_hacc,
            mode_report_delay_s=args.mode_report_delay,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    from swarm_agent.vehicles.mavsdk_log import quiet_mavsdk

    quiet_mavsdk(args.mavsdk_log)
    try:
        asyncio.run(_serve(AutopilotSim(config)))
    except OSError as exc:
        print(f"swarm-agent autopilot-sim: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # the MAVSDK connection errors are plain Exceptions
        if type(exc).__name__ != "MavsdkConnectionError":
            raise
        print(f"swarm-agent autopilot-sim: --connect {args.connect}: {exc}", file=sys.stderr)
        return 2
    return 0


async def _serve(sim: Any) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, stop.set)
    task = asyncio.create_task(sim.run(stop))
    ready = asyncio.create_task(sim.ready.wait())
    await asyncio.wait({task, ready}, return_when=asyncio.FIRST_COMPLETED)
    if ready.done():
        cfg = sim.config
        print(
            f"autopilot-sim: sysid {cfg.sysid} on {cfg.connect}, home {cfg.start_ne}",
            file=sys.stderr,
            flush=True,
        )
    else:
        ready.cancel()
    await task
