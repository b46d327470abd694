"""``swarm-agent base start|stop|land|watch --radio URL --key FILE [--expect 1,2,3]``: the
base station. start/stop/land send the command until every expected UAV's broadcast state
confirms it or ``--timeout`` passes (exit 0 when all confirmed, 1 naming those that did
not, or when no UAV was heard at all, 2 on bad arguments); watch listens only."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path
from typing import TYPE_CHECKING

from swarm_agent.cli import UsageError

if TYPE_CHECKING:
    from swarm_agent.core.messages import Command, Keyring
    from swarm_agent.radios.base import Radio
    from swarm_agent.runtime.base_station import CommandReport


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    base = sub.add_parser("base", help="send START/STOP/LAND to the UAVs, or watch them")
    commands = base.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in ("start", "stop", "land"):
        p = commands.add_parser(name, help=f"broadcast {name.upper()} until confirmed")
        p.add_argument("--radio", required=True, help="radio URL, e.g. udp-broadcast://:47000")
        p.add_argument("--key", type=Path, required=True, help="fleet key file")
        p.add_argument("--target", type=int, default=0, help="UAV id (0: all, the default)")
        p.add_argument(
            "--expect",
            default="",
            help="UAV ids that must confirm, e.g. 1,2,3 or 1-4 (plus every UAV heard)",
        )
        p.add_argument("--repeat", type=int, default=3, help="send at least this many times")
        p.add_argument(
            "--interval", type=float, default=0.5, help="seconds between repeats (default 0.5)"
        )
        p.add_argument(
            "--timeout",
            type=float,
            default=10.0,
            help="give up after this many seconds without every confirmation (default 10)",
        )
        p.add_argument(
            "--listen",
            type=float,
            default=2.5,
            help="with no UAV expected: seconds to watch for answers after sending",
        )
        p.add_argument(
            "--hops",
            type=int,
            default=None,
            help="how many times UAVs may relay the command to UAVs out of reach "
            "(default 8; 0: not relayed, the 31-byte frame of agents without the relay)",
        )
        p.set_defaults(func=run)
    from swarm_agent.cli.watch import register_watch

    register_watch(commands)


def run(args: argparse.Namespace) -> int:
    from swarm_agent.core.messages import Command
    from swarm_agent.radios.factory import open_radio
    from swarm_agent.runtime.keys import KeyFileError, load_keyring

    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1 (got {args.repeat})")
    if not 0 <= args.target <= 65535:
        raise UsageError(f"--target must be a UAV id 0..65535 (got {args.target})")
    if args.hops is not None and not 0 <= args.hops <= 255:
        raise UsageError(f"--hops must be 0..255 (got {args.hops})")
    if args.listen < 0:
        raise UsageError(f"--listen must be >= 0 (got {args.listen})")
    if not args.interval > 0:
        raise UsageError(f"--interval must be > 0 (got {args.interval})")
    if not args.timeout >= 0:
        raise UsageError(f"--timeout must be >= 0 (got {args.timeout})")
    expect = parse_uav_ids(args.expect)
    if args.target and expect - {args.target}:
        raise UsageError(f"--expect names UAVs other than --target {args.target}")
    try:
        keyring = load_keyring(args.key)
        radio = open_radio(args.radio, node_id=0)
    except (KeyFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    command = Command[args.command.upper()]
    report = asyncio.run(_send(radio, keyring, command, expect, args))
    print(
        f"sent {report.command} x{report.frames_sent} to {args.target or 'all'}"
        f" over {report.elapsed_s:.1f} s"
    )
    for uid in sorted(report.expected | report.before.keys() | report.after.keys()):
        print(f"  {report.describe(uid)}")
    if not report.expected:
        print("no UAV heard, none expected (name them with --expect): nothing confirmed")
        return 1
    if report.missing:
        names = ", ".join(str(u) for u in report.missing)
        print(f"{report.command} NOT confirmed by uav {names} within {args.timeout:g} s")
        return 1
    print(f"{report.command} confirmed by all {len(report.expected)} expected UAVs")
    return 0


def parse_uav_ids(text: str) -> set[int]:
    """``"1,2,5-7"`` → {1, 2, 5, 6, 7}; UsageError naming the bad part."""
    ids: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        lo_s, dash, hi_s = part.partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if dash else lo
        except ValueError:
            raise UsageError(f"--expect: {part!r} is not a UAV id or a range like 1-4") from None
        if not (1 <= lo <= hi <= 65535):
            raise UsageError(f"--expect: {part!r} must be UAV ids 1..65535, low to high")
        ids.update(range(lo, hi + 1))
    return ids


async def _send(
    radio: Radio, keyring: Keyring, command: Command, expect: set[int], args: argparse.Namespace
) -> CommandReport:
    from swarm_agent.runtime.base_station import DEFAULT_HOP_LIMIT, BaseStation
    from swarm_agent.runtime.netguard import install_frame_filter

    hops = DEFAULT_HOP_LIMIT if args.hops is None else args.hops
    install_frame_filter(radio)
    await radio.open()
    try:
        return await BaseStation(radio, keyring, hop_limit=hops).command(
            command,
            target_id=args.target,
            expect=expect,
            repeat=args.repeat,
            interval_s=args.interval,
            timeout_s=args.timeout,
            listen_after_s=args.listen,
        )
    finally:
        await radio.close()
