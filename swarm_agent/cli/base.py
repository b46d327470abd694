"""``swarm-agent base start|stop|land --radio URL --key FILE``: the base station."""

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
    p = sub.add_parser("base", help="send START/STOP/LAND to the UAVs")
    p.add_argument("command", choices=["start", "stop", "land"])
    p.add_argument("--radio", required=True, help="radio URL, e.g. udp-broadcast://:47000")
    p.add_argument("--key", type=Path, required=True, help="fleet key file")
    p.add_argument("--target", type=int, default=0, help="UAV id (0: all, the default)")
    p.add_argument("--repeat", type=int, default=3, help="send this many times (lossy links)")
    p.add_argument("--listen", type=float, default=2.5, help="seconds to watch for responses")
    p.add_argument(
        "--hops",
        type=int,
        default=None,
        help="how many times UAVs may relay the command to UAVs out of reach "
        "(default 8; 0: not relayed, the 31-byte frame of agents without the relay)",
    )
    p.set_defaults(func=run)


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
    try:
        keyring = load_keyring(args.key)
        radio = open_radio(args.radio, node_id=0)
    except (KeyFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    command = Command[args.command.upper()]
    report = asyncio.run(_send(radio, keyring, command, args))
    print(f"sent {report.command} x{report.frames_sent} to {args.target or 'all'}")
    if not report.after:
        print("no UAV heard")
    for uid in sorted(report.after):
        before = report.before.get(uid, "?")
        after = report.after[uid]
        mark = "changed" if before != after else "unchanged"
        print(f"  uav {uid}: {before} -> {after} ({mark})")
    return 0


async def _send(
    radio: Radio, keyring: Keyring, command: Command, args: argparse.Namespace
) -> CommandReport:
    from swarm_agent.runtime.base_station import DEFAULT_HOP_LIMIT, BaseStation

    hops = DEFAULT_HOP_LIMIT if args.hops is None else args.hops
    await radio.open()
    try:
        return await BaseStation(radio, keyring, hop_limit=hops).command(
            command, target_id=args.target, repeat=args.repeat, listen_after_s=args.listen
        )
    finally:
        await radio.close()
