"""``swarm-agent base watch --radio URL --key FILE [--log FILE] [--web HOST:PORT]``: the
operator's live view. Listens only (authenticated; it sends nothing), so it runs beside
``base start|stop|land`` from another terminal."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_agent.cli import UsageError

if TYPE_CHECKING:
    from swarm_agent.core.messages import Keyring
    from swarm_agent.radios.base import Radio
    from swarm_agent.watch.listen import WatchLog
    from swarm_agent.watch.view import SwarmView

#: Terminal refreshes per second (the issue asks for at least 2).
REFRESH_HZ = 4.0


def register_watch(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = commands.add_parser(
        "watch",
        help="live view of every UAV heard (listens only)",
        description=(
            "Listen to the UAVs' authenticated FLOCAM broadcasts and show every UAV heard: "
            "state, position from the origin, speed, closest neighbour, message age and "
            "loss, GPS accuracy, alerts. Sends nothing. Ctrl-C quits."
        ),
    )
    p.add_argument("--radio", required=True, help="radio URL, e.g. udp-broadcast://:47000")
    p.add_argument("--key", type=Path, required=True, help="fleet key file")
    p.add_argument(
        "--profile",
        type=Path,
        help="a mission profile: its origin and safety distances (default: the first UAV "
        "heard is the origin, SPEC's default distances)",
    )
    p.add_argument("--origin", metavar="LAT,LON,ALT", help="origin (deg, deg, m AMSL)")
    p.add_argument("--safety-distance", type=float, metavar="M", help="safety distance, m")
    p.add_argument("--min-flock-distance", type=float, metavar="M", help="inside flocks, m")
    p.add_argument("--log", type=Path, metavar="FILE", help="record what is heard (JSON lines)")
    p.add_argument("--web", metavar="HOST:PORT", help="also serve a live web page there")
    p.add_argument("--duration", type=float, metavar="S", help="quit after S seconds")
    p.set_defaults(func=run_watch)


def _origin(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise UsageError(
            f"--origin {text!r}: expected LAT,LON,ALT, e.g. 50.685,10.938,510"
        ) from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise UsageError(f"--origin {text!r}: latitude −90…90, longitude −180…180, finite altitude")
    return lat, lon, alt


def build_view(args: argparse.Namespace) -> SwarmView:
    """The view the arguments ask for (origin and limits); UsageError on bad input."""
    from swarm_agent.core.geo import Origin
    from swarm_agent.watch.view import SwarmView

    origin: Origin | None = None
    source = "given"
    safety, min_flock, period = 5.0, 2.0, 1.0
    if args.origin is not None and args.profile is not None:
        raise UsageError("give --origin or --profile, not both")
    if args.profile is not None:
        from swarm_agent.config.profile import load_profile

        prof = load_profile(args.profile)
        o = prof.mission.origin
        origin = Origin(float(o.lat_deg), float(o.lon_deg), float(o.alt_amsl_m))
        source = f"profile {args.profile}"
        b = prof.behaviour_params()
        safety, min_flock, period = b.safety_distance_m, b.min_flock_distance_m, b.comm_period_s
    if args.origin is not None:
        origin = Origin(*_origin(args.origin))
        source = "--origin"
    for name, value in (
        ("--safety-distance", args.safety_distance),
        ("--min-flock-distance", args.min_flock_distance),
    ):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"{name} must be a positive number of metres (got {value})")
    safety = args.safety_distance if args.safety_distance is not None else safety
    min_flock = args.min_flock_distance if args.min_flock_distance is not None else min_flock
    return SwarmView(
        origin,
        safety_distance_m=safety,
        min_flock_distance_m=min_flock,
        comm_period_s=period,
        origin_source=source,
    )


def run_watch(args: argparse.Namespace) -> int:
    from swarm_agent.radios.factory import open_radio
    from swarm_agent.runtime.keys import KeyFileError, load_keyring
    from swarm_agent.watch.listen import WatchLog
    from swarm_agent.watch.web import parse_host_port

    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration must be > 0 seconds (got {args.duration})")
    web: tuple[str, int] | None = None
    if args.web is not None:
        try:
            web = parse_host_port(args.web)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    view = build_view(args)
    try:
        keyring = load_keyring(args.key)
        radio = open_radio(args.radio, node_id=0)
    except (KeyFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    log: WatchLog | None = None
    if args.log is not None:
        try:
            log = WatchLog(args.log)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    try:
        return asyncio.run(_watch(args, radio, keyring, view, log, web))
    except ValueError as exc:  # the web port could not be bound
        raise UsageError(str(exc)) from None


async def _watch(
    args: argparse.Namespace,
    radio: Radio,
    keyring: Keyring,
    view: SwarmView,
    log: WatchLog | None,
    web: tuple[str, int] | None,
) -> int:
    from rich.console import Console
    from rich.live import Live

    from swarm_agent.watch.listen import listen, start_record
    from swarm_agent.watch.terminal import render
    from swarm_agent.watch.web import LivePage, bound_url

    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    deadline = None if args.duration is None else loop.time() + args.duration
    console = Console()
    rc = 0
    await radio.open()
    if log is not None:
        log.write(start_record(view, time.time(), radio=args.radio))
    listener = asyncio.create_task(
        listen(radio, keyring, view, wall=time.time, log=log), name="watch-listen"
    )
    try:
        async with contextlib.AsyncExitStack() as stack:
            if web is not None:
                page = LivePage(lambda: view.snapshot(time.time(), trails=True).to_json())
                server = await stack.enter_async_context(page.serving(*web))
                console.print(f"live page: {bound_url(server)}")
            if log is not None:
                console.print(f"logging to {log.path}")
            with Live(
                render(view.snapshot(time.time())),
                console=console,
                refresh_per_second=REFRESH_HZ,
                vertical_overflow="crop",
            ) as live:
                while not stop.is_set() and not listener.done():
                    if deadline is not None and loop.time() >= deadline:
                        break
                    live.update(render(view.snapshot(time.time()), height=console.height))
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(stop.wait(), 1.0 / REFRESH_HZ)
                live.update(render(view.snapshot(time.time())))
            if listener.done() and not listener.cancelled():
                exc = listener.exception()
                reason = f": {exc}" if exc else " (radio closed)"
                print(f"swarm-agent base watch: stopped listening{reason}", file=sys.stderr)
                rc = 1
    finally:
        listener.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await listener
        with contextlib.suppress(Exception):
            await radio.close()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            loop.remove_signal_handler(sig)
        if log is not None:
            log.write(_stop_record(view))
            log.close()
    print(f"heard {len(view.tracks)} UAV(s), {view.accepted} frames accepted")
    return rc


def _stop_record(view: SwarmView) -> dict[str, Any]:
    return {
        "event": "watch_stop",
        "ts": round(time.time(), 4),
        "accepted": view.accepted,
        "rejected": dict(view.rejected),
    }
