"""``swarm-agent report DIR``: rebuild a sweep's summary and figures from DIR/runs.csv,
or a flight's trajectory, metrics and figures from the logs in DIR. More in docs/modules.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError


def register(subparsers: Any) -> None:
    """Add the ``report`` verb."""
    p = subparsers.add_parser(
        "report",
        help="re-render a sweep's summary, or a flight's metrics and figures from its logs",
        description=(
            "With DIR/runs.csv: rebuild DIR/summary.csv, summary.json and fig_*.png. "
            "With agent logs (*.jsonl) in DIR: write trajectory.csv, metrics.json and "
            "the figures of the flight, as swarm-agent sim does."
        ),
    )
    p.add_argument(
        "dir",
        metavar="DIR",
        help="output directory of swarm-agent sweep, a folder of logs, or a base watch log",
    )
    p.add_argument(
        "--out", type=Path, help="where a flight report goes (default DIR; not for sweeps)"
    )
    p.add_argument("--no-figures", action="store_true", help="flight report: skip the PNGs")
    p.add_argument("--no-replay", action="store_true", help="flight report: skip replay.html")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Rebuild the report; prints one line per setup (sweep) or per UAV (flight)."""
    from swarm_agent.experiments.sweep import GridError, write_report

    out = Path(args.dir)
    if out.is_file():
        return _watched(out, args)
    if not out.is_dir():
        raise UsageError(f"{out}: not a directory")
    if not (out / "runs.csv").exists():
        from swarm_agent.analysis.flight_report import find_logs, is_flight_folder
        from swarm_agent.watch.report import find_watch_logs

        watched = find_watch_logs(out)
        if watched and len(watched) == len(find_logs(out)):
            if len(watched) > 1:
                raise UsageError(
                    f"{out}: {len(watched)} base watch logs; name one: "
                    + ", ".join(str(p) for p in watched)
                )
            return _watched(watched[0], args, default_out=out)
        if is_flight_folder(out):
            return _flight(out, args)
        raise UsageError(f"{out}: no runs.csv (a sweep) and no *.jsonl agent logs (a flight)")
    if getattr(args, "out", None) is not None:
        raise UsageError("--out applies to flight reports only (a sweep's report goes into DIR)")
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
            f"unfinished {_share(s['unfinished_share'])}" + _crowd(s)
        )
    print(f"summary in {out / 'summary.csv'}")
    return 0


def _watched(log: Path, args: argparse.Namespace, default_out: Path | None = None) -> int:
    """A flight report from a ``base watch --log`` file."""
    from swarm_agent.analysis.flight_report import FlightReportError
    from swarm_agent.watch.report import is_watch_log, write_watch_report

    if not is_watch_log(log):
        raise UsageError(
            f"{log}: not a directory, and not a base watch log (no watch_start record first)"
        )
    out = args.out if args.out is not None else (default_out or log.parent)
    try:
        rep = write_watch_report(
            log,
            out,
            figures=not getattr(args, "no_figures", False),
            replay=not getattr(args, "no_replay", False),
        )
    except FlightReportError as exc:
        raise UsageError(str(exc)) from None
    return _print_flight(rep)


def _flight(folder: Path, args: argparse.Namespace) -> int:
    from swarm_agent.analysis.flight_report import FlightReportError, write_flight_report

    try:
        rep = write_flight_report(
            folder,
            args.out,
            figures=not getattr(args, "no_figures", False),
            replay=not getattr(args, "no_replay", False),
        )
    except FlightReportError as exc:
        raise UsageError(str(exc)) from None
    return _print_flight(rep)


def _print_flight(rep: Any) -> int:
    import sys

    for w in rep.warnings:
        print(f"warning: {w}", file=sys.stderr)
    m = rep.metrics
    for u in m["uavs"]:
        t, d = u["mission_time_s"], u["min_distance_m"]
        print(
            f"uav {u['id']:<4} {m['final_states'][str(u['id'])] or 'no agent_stop':<14} "
            f"goal {'reached' if u['reached_goal'] else 'not reached':<12} "
            f"mission time {'n/a' if t is None else f'{t:.2f} s':<9} "
            f"min distance {'n/a' if d is None else f'{d:.2f} m'}"
        )
    d = m["min_distance_m"]
    print(
        f"all reached {m['all_reached']}, min distance "
        f"{'n/a' if d is None else f'{d:.2f} m'}, safety violations {m['safety_violations']}"
    )
    print(f"report in {rep.out_dir}")
    return 0


def _fmt(stat: dict[str, Any]) -> str:
    if stat["mean"] is None:
        return "   n/a      "
    ci = stat["ci"]
    return f"{stat['mean']:6.2f} ± {ci:4.2f}" if ci is not None else f"{stat['mean']:6.2f}       "


def _crowd(s: dict[str, Any]) -> str:
    """Pairs under the safety distance per run, the closest approach, the time ratio."""
    pairs = s.get("safety_pairs_per_run") or {}
    if pairs.get("mean") is None:
        return ""  # a runs.csv of an older version
    closest = s.get("closest_m")
    ratio = s.get("time_ratio_max")
    return (
        f"  pairs under safety/run {pairs['mean']:.2f} (max {s['safety_pairs_max']:.0f})"
        f"  closest {'n/a' if closest is None else f'{closest:.2f} m'}"
        f"  worst time/ideal {'n/a' if ratio is None else f'{ratio:.2f}'}"
    )


def _share(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.0f} %"
