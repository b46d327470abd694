"""``swarm-agent report DIR``: rebuild a sweep's summary and figures from DIR/runs.csv.

May import ``swarm_agent.sim.sweep`` and the standard library.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError


def register(subparsers: Any) -> None:
    """Add the ``report`` verb."""
    p = subparsers.add_parser(
        "report",
        help="re-render a sweep's summary and figures",
        description="Rebuild DIR/summary.csv, summary.json and fig_*.png from DIR/runs.csv.",
    )
    p.add_argument("dir", metavar="DIR", help="output directory of swarm-agent sweep")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Rebuild the report; prints one line per setup."""
    from swarm_agent.sim.sweep import GridError, write_report

    out = Path(args.dir)
    if not out.is_dir():
        raise UsageError(f"{out}: not a directory")
    try:
        summary = write_report(out)
    except GridError as exc:
        raise UsageError(str(exc)) from None
    for s in summary:
        t = s["mission_time_s"]
        d = s["min_distance_m"]
        print(
            f"{s['setup']:<24} runs {s['runs']:>3}  mission time {_fmt(t)} s  "
            f"min distance {_fmt(d)} m  violations {_share(s['violation_share'])}  "
            f"unfinished {_share(s['unfinished_share'])}"
        )
    print(f"summary in {out / 'summary.csv'}")
    return 0


def _fmt(stat: dict[str, Any]) -> str:
    if stat["mean"] is None:
        return "   n/a      "
    ci = stat["ci"]
    return f"{stat['mean']:6.2f} ± {ci:4.2f}" if ci is not None else f"{stat['mean']:6.2f}       "


def _share(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.0f} %"
