"""A sweep flown: every (setup, seed) in a process pool (or on a cluster), resumable."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm_agent.experiments.sweep.grid import (
    Grid,
    GridError,
    Setup,
    apply_overrides,
    load_toml,
    toml_dumps,
)
from swarm_agent.experiments.sweep.report import write_report
from swarm_agent.experiments.sweep.runlog import (
    Runner,
    Task,
    atomic_write,
    csv_header,
    csv_line,
    default_runner,
    execute,
    read_runs,
)


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did."""

    out_dir: Path
    ran: int
    """Runs executed now."""
    skipped: int
    """Runs already in runs.csv (resumed)."""
    failed: int
    """Runs executed now that raised."""
    summary: list[dict[str, Any]]


def _progress(enabled: bool) -> Any:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        disable=not enabled,
    )


def run_sweep(
    grid: Grid,
    out_dir: str | Path,
    *,
    repeat: int | None = None,
    seed_base: int | None = None,
    jobs: int | None = None,
    runner: Runner | None = None,
    keep_runs: bool = False,
    figures: bool = False,
    progress: bool = True,
    only: str | None = None,
    cluster: str | None = None,
    batch: int | None = None,
    cluster_timeout_s: float = 10.0,
) -> SweepResult:
    """Fly every setup of ``grid`` ``repeat`` times; resumable; writes OUT/runs.csv etc.

    ``jobs`` worker processes (default: all cores); with ``jobs == 1`` runs in this
    process (then ``runner`` need not be picklable). ``keep_runs`` gives each run its
    own ``OUT/runs/<setup>/seed_<n>/`` for the runner's files (``figures`` asks it for
    PNGs). ``only`` is a regular expression that setup names must match. ``cluster``
    (``tcp://HOST:PORT`` or ``local``) flies the runs on a Dask cluster instead, in
    batches of ``batch`` runs (see ``swarm_agent.experiments.sweep.cluster``); the cluster is
    reached before anything is written, so a bad address changes nothing.
    """
    out = Path(out_dir)
    repeat = repeat if repeat is not None else (grid.repeat or 30)
    seed_base = seed_base if seed_base is not None else (grid.seed_base or 0)
    if repeat < 1:
        raise GridError(f"repeat must be ≥ 1, got {repeat}")
    jobs = jobs or os.cpu_count() or 1
    runner = runner or default_runner
    setups = list(grid.setups)
    if only is not None:
        try:
            pattern = re.compile(only)
        except re.error as exc:
            raise GridError(f"only: bad regular expression {only!r}: {exc}") from None
        setups = [s for s in setups if pattern.search(s.name)]
        if not setups:
            raise GridError(f"only: no setup name matches {only!r}")
    with ExitStack() as stack:
        client = None
        if cluster is not None:
            from swarm_agent.experiments.sweep import cluster as sweep_cluster

            if batch is not None and batch < 1:
                raise GridError(f"batch must be ≥ 1, got {batch}")
            try:
                client = stack.enter_context(
                    sweep_cluster.open_client(cluster, workers=jobs, timeout_s=cluster_timeout_s)
                )
            except sweep_cluster.ClusterError as exc:
                raise GridError(str(exc)) from None
        return _sweep(
            grid,
            out,
            setups,
            repeat,
            seed_base,
            jobs,
            runner,
            keep_runs,
            figures,
            progress,
            client,
            batch,
        )


def _sweep(
    grid: Grid,
    out: Path,
    setups: Sequence[Setup],
    repeat: int,
    seed_base: int,
    jobs: int,
    runner: Runner,
    keep_runs: bool,
    figures: bool,
    progress: bool,
    client: Any,
    batch: int | None,
) -> SweepResult:
    out.mkdir(parents=True, exist_ok=True)
    _write_sweep_record(grid, out, repeat, seed_base)
    runs_csv = out / "runs.csv"
    done = _resume_run_log(runs_csv)
    tasks = _tasks(out, setups, repeat, seed_base, done, runner, keep_runs, figures)
    skipped = len(setups) * repeat - len(tasks)
    failed = _execute(grid.name, runs_csv, tasks, jobs, progress, client, batch)
    summary = write_report(out)
    return SweepResult(out, len(tasks), skipped, failed, summary)


def _write_sweep_record(grid: Grid, out: Path, repeat: int, seed_base: int) -> None:
    """``sweep.json``: the grid, its setups and groups, as this sweep ran them."""
    atomic_write(
        out / "sweep.json",
        json.dumps(
            {
                "grid": str(grid.path),
                "name": grid.name,
                "repeat": repeat,
                "seed_base": seed_base,
                "setups": [s.to_dict() for s in grid.setups],
                "groups": [g.to_dict() for g in grid.groups.values()],
            },
            indent=2,
        )
        + "\n",
    )


def _resume_run_log(runs_csv: Path) -> set[tuple[str, int]]:
    """The (setup, seed) runs already done; failed rows and a torn last line dropped."""
    if not runs_csv.exists():
        atomic_write(runs_csv, csv_header())
        return set()
    kept = [r for r in read_runs(runs_csv) if r["status"] == "ok"]
    # Drop failed rows (they are retried) and any torn line, atomically.
    atomic_write(runs_csv, csv_header() + "".join(csv_line(r) for r in kept))
    return {(r["setup"], r["seed"]) for r in kept}


def _tasks(
    out: Path,
    setups: Sequence[Setup],
    repeat: int,
    seed_base: int,
    done: set[tuple[str, int]],
    runner: Runner,
    keep_runs: bool,
    figures: bool,
) -> list[Task]:
    """The runs still to do, seed-major (an interrupted sweep has every setup at about the
    same repetition count); a setup with overrides gets its derived scenario file."""
    tasks = []
    for s in setups:
        path = s.scenario
        if s.overrides:
            scen_dir = out / "scenarios"
            scen_dir.mkdir(exist_ok=True)
            path = scen_dir / f"{s.name}.toml"
            derived = apply_overrides(load_toml(s.scenario, "scenario"), s.overrides)
            atomic_write(path, toml_dumps(derived))
        for k in range(repeat):
            seed = seed_base + k
            if (s.name, seed) in done:
                continue
            run_dir = out / "runs" / s.name / f"seed_{seed}" if keep_runs else None
            tasks.append(
                Task(
                    s.name, s.group, s.scenario_ref, path, seed, s.params, run_dir, figures, runner
                )
            )
    tasks.sort(key=lambda t: t.seed)
    return tasks


def _execute(
    name: str,
    runs_csv: Path,
    tasks: list[Task],
    jobs: int,
    progress: bool,
    client: Any,
    batch: int | None,
) -> int:
    """Run ``tasks`` (on the cluster, in this process, or in a process pool), appending
    each finished row to ``runs_csv``; the number of failed runs."""
    failed = 0
    fd = os.open(runs_csv, os.O_WRONLY | os.O_APPEND)
    try:

        def record(row: dict[str, Any]) -> None:
            nonlocal failed
            failed += row["status"] != "ok"
            # One write of a whole line: an interruption leaves at most a torn last line.
            os.write(fd, csv_line(row).encode("utf-8"))

        if client is not None:
            from swarm_agent.experiments.sweep import cluster as sweep_cluster

            with _progress(progress) as bar:
                tid = bar.add_task(name, total=len(tasks), failed=0)
                sweep_cluster.run_batches(
                    client,
                    tasks,
                    batch or sweep_cluster.DEFAULT_BATCH,
                    record,
                    lambda n: bar.update(tid, advance=n, failed=failed),
                )
        elif jobs == 1 or len(tasks) <= 1:
            with _progress(progress) as bar:
                tid = bar.add_task(name, total=len(tasks), failed=0)
                for task in tasks:
                    record(execute(task))
                    bar.update(tid, advance=1, failed=failed)
        else:
            pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)))
            try:
                # Submit (and so start the workers) before the progress bar's thread exists.
                futures: list[Future[dict[str, Any]]] = [pool.submit(execute, t) for t in tasks]
                with _progress(progress) as bar:
                    tid = bar.add_task(name, total=len(tasks), failed=0)
                    for fut in as_completed(futures):
                        record(fut.result())
                        bar.update(tid, advance=1, failed=failed)
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        os.close(fd)
    return failed
