"""``swarm-agent sweep GRID.toml``: fly a grid of scenarios × seeds in a process pool
(or on a Dask cluster with ``--cluster``). More in docs/modules.md."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError


def register(subparsers: Any) -> None:
    """Add the ``sweep`` verb."""
    p = subparsers.add_parser(
        "sweep",
        help="run a grid of scenarios × seeds and summarise it",
        description=(
            "Run every setup of GRID.toml REPEAT times (seeds SEED_BASE…) in parallel; "
            "an interrupted sweep resumes where it stopped when started again with the "
            "same --out."
        ),
    )
    p.add_argument("grid", metavar="GRID.toml", help="grid file (format: docs/modules.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--repeat", type=int, default=None, help="runs per setup (default: the grid's, or 30)"
    )
    p.add_argument(
        "--seed-base", type=int, default=None, help="first seed (default: the grid's, or 0)"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help=f"worker processes (default: all cores, {os.cpu_count()})",
    )
    p.add_argument("--only", metavar="REGEX", help="only setups whose name matches REGEX")
    p.add_argument(
        "--keep-runs",
        action="store_true",
        help="keep each run's files in DIR/runs/<setup>/seed_<n>/",
    )
    p.add_argument("--figures", action="store_true", help="with --keep-runs: per-run figures too")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help=(
            "run on a Dask cluster: tcp://HOST:PORT of a running `dask scheduler`, or "
            "'local' for a LocalCluster of --jobs workers (needs the 'cluster' extra)"
        ),
    )
    p.add_argument(
        "--batch",
        type=int,
        default=None,
        metavar="N",
        help="with --cluster: runs per Dask task (default 4)",
    )
    p.add_argument(
        "--cluster-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="with --cluster: seconds to wait for the scheduler (default 10)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the sweep; 0 if every run completed, 1 if some failed."""
    from swarm_agent.experiments.sweep import GridError, load_grid, run_sweep

    if args.repeat is not None and args.repeat < 1:
        raise UsageError(f"--repeat must be ≥ 1, got {args.repeat}")
    if args.seed_base is not None and args.seed_base < 0:
        raise UsageError(f"--seed-base must be ≥ 0, got {args.seed_base}")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be ≥ 1, got {args.jobs}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    if args.batch is not None and (args.cluster is None or args.batch < 1):
        raise UsageError(f"--batch {args.batch}: needs --cluster and must be ≥ 1")
    if args.cluster_timeout <= 0:
        raise UsageError(f"--cluster-timeout must be > 0, got {args.cluster_timeout}")
    if args.figures and not args.keep_runs:
        raise UsageError("--figures needs --keep-runs (figures are written per run)")
    try:
        grid = load_grid(args.grid)
        result = run_sweep(
            grid,
            args.out,
            repeat=args.repeat,
            seed_base=args.seed_base,
            jobs=args.jobs,
            keep_runs=args.keep_runs,
            figures=args.figures,
            progress=not args.no_progress and sys.stderr.isatty(),
            only=args.only,
            cluster=args.cluster,
            batch=args.batch,
            cluster_timeout_s=args.cluster_timeout,
        )
    except GridError as exc:
        raise UsageError(str(exc)) from None
    print(
        f"{grid.name}: {result.ran} run(s) done, {result.skipped} already there, "
        f"{result.failed} failed; summary in {result.out_dir / 'summary.csv'}"
    )
    if result.failed:
        print(
            f"swarm-agent sweep: {result.failed} run(s) failed; see the error column of "
            f"{result.out_dir / 'runs.csv'}",
            file=sys.stderr,
        )
        return 1
    return 0
