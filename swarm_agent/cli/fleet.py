"""``swarm-agent fleet check|deploy|start|status|stop|collect FLEET.toml``: one operation
on every host of a fleet file, concurrently over ssh. More in docs/modules.md."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError

_HELP = {
    "check": "reachability, Python and swarm-agent versions, clock offset",
    "deploy": "copy each host's profile and the fleet key (mode 0600)",
    "start": "start the agents detached (logs on the hosts)",
    "status": "each agent's process and mission state from its log",
    "stop": "SIGTERM the agents (they land and exit), SIGKILL after the timeout",
    "collect": "download the hosts' logs into OUT/<host>/",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "fleet",
        help="deploy, start, watch and stop agents on the UAVs over ssh",
        description=(
            "Run one operation on every host of a fleet file (or those named by --hosts)"
            " concurrently over ssh and print a summary table. Exit code 0 when every host"
            " succeeded, 1 when any failed, 2 for a bad fleet file or arguments (then nothing"
            " connects). See profiles/fleet.example.toml."
        ),
    )
    p.add_argument(
        "operation",
        choices=list(_HELP),
        help="; ".join(f"{k}: {v}" for k, v in _HELP.items()),
    )
    p.add_argument("fleet_file", type=Path, metavar="FLEET.toml", help="the fleet file")
    p.add_argument("--hosts", metavar="NAME,NAME", help="only these hosts (comma-separated names)")
    p.add_argument("--out", type=Path, metavar="DIR", help="collect: local folder for the logs")
    p.add_argument(
        "--json", action="store_true", help="print the results as JSON instead of a table"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swarm_agent import __version__
    from swarm_agent.fleet.config import load_fleet
    from swarm_agent.fleet.ops import Context, run_operation

    fleet = load_fleet(args.fleet_file)
    names = [n.strip() for n in args.hosts.split(",") if n.strip()] if args.hosts else None
    try:
        hosts = fleet.select(names)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.operation == "collect" and args.out is None:
        raise UsageError("collect needs --out DIR (the local folder for the logs)")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: not a directory")
    ctx = Context(fleet=fleet, out=args.out, local_version=__version__)
    results = asyncio.run(run_operation(args.operation, hosts, ctx))
    if args.json:
        print(
            json.dumps(
                [{"host": r.host, "ok": r.ok, "error": r.error, **r.data} for r in results],
                indent=2,
            )
        )
    else:
        _table(args.operation, str(args.fleet_file), results)
    return 0 if all(r.ok for r in results) else 1


def _table(operation: str, source: str, results: list[Any]) -> None:
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    columns: list[str] = []
    for r in results:
        columns += [c for c in r.columns if c not in columns]
    failed = sum(not r.ok for r in results)
    table = Table()
    table.add_column("host")
    table.add_column("ok")
    for c in columns:
        table.add_column(c)
    table.add_column("error")
    for r in results:
        # Text, not markup: host output may contain [brackets].
        table.add_row(
            Text(r.host),
            Text("yes", style="green") if r.ok else Text("FAILED", style="bold red"),
            *(Text(r.columns.get(c, "")) for c in columns),
            Text(r.error),
        )
    console = Console(file=sys.stdout, soft_wrap=False, width=max(100, _width()))
    console.print(table)
    summary = f"fleet {operation} {source}: {len(results) - failed} of {len(results)} hosts ok"
    console.print(Text(summary, style="bold red" if failed else "bold"), soft_wrap=True)


def _width() -> int:
    import shutil

    return shutil.get_terminal_size((120, 24)).columns
