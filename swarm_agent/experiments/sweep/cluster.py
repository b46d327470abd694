"""Sweeps on a Dask distributed cluster: ``swarm-agent sweep GRID --cluster ADDRESS``.

More in docs/modules.md."""

from __future__ import annotations

import re
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm_agent.experiments.sweep.runlog import Task

#: ``tcp://HOST:PORT`` (also ``tls://``), or ``local`` for a LocalCluster on this machine.
ADDRESS = re.compile(r"^(tcp|tls)://[A-Za-z0-9.\-\[\]:]+:\d{1,5}$")
#: Runs per Dask task unless told: big enough to hide the scheduler's few ms per task.
DEFAULT_BATCH = 4


class ClusterError(ValueError):
    """The cluster address is malformed, unreachable, or the extra is not installed."""


def check_address(address: str) -> None:
    """Raise ClusterError unless ``address`` is ``local`` or ``tcp://HOST:PORT``."""
    if address != "local" and not ADDRESS.match(address):
        raise ClusterError(
            f"--cluster {address!r}: expected tcp://HOST:PORT (a running `dask scheduler`) "
            "or 'local'"
        )


@contextmanager
def open_client(address: str, *, workers: int, timeout_s: float) -> Iterator[Any]:
    """A connected ``distributed.Client`` (and its LocalCluster for ``local``)."""
    check_address(address)
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError(
            "--cluster needs Dask: pip install 'swarm-agent[cluster]' (dask, distributed)"
        ) from None
    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster, timeout=timeout_s)
        else:
            client = Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise ClusterError(
            f"--cluster {address}: no Dask scheduler answered within {timeout_s:g} s ({exc})"
        ) from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_batch(tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """Fly the runs of one batch on a worker (``execute`` never raises)."""
    from swarm_agent.experiments.sweep.runlog import execute

    return [execute(t) for t in tasks]


def batches(tasks: Sequence[Task], size: int) -> list[list[Task]]:
    """``tasks`` cut into consecutive batches of at most ``size``."""
    if size < 1:
        raise ClusterError(f"--batch must be ≥ 1, got {size}")
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def run_batches(
    client: Any,
    tasks: Sequence[Task],
    batch: int,
    record: Callable[[dict[str, Any]], None],
    advance: Callable[[int], None],
) -> None:
    """Submit ``tasks`` in batches and ``record`` every row as its batch comes back."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    todo = batches(tasks, batch)
    futures = [
        client.submit(_run_batch, b, pure=False, key=f"swarm-sweep-{token}-{k}")
        for k, b in enumerate(todo)
    ]
    of = {f.key: b for f, b in zip(futures, todo, strict=True)}
    try:
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except Exception as exc:  # the scheduler gave up on it (KilledWorker, …)
                error = f"cluster: {type(exc).__name__}: {exc}"[:500]
                rows = [_failed_row(t, error) for t in of[fut.key]]
            for row in rows:
                record(row)
            advance(len(rows))
    finally:
        for fut in futures:
            fut.cancel()


def _failed_row(task: Task, error: str) -> dict[str, Any]:
    """The row of a run whose batch the cluster could not fly (e.g. its workers died)."""
    return {
        "setup": task.setup,
        "group": task.group,
        "scenario": task.scenario_ref,
        "seed": task.seed,
        "max_speed_mps": task.params.get("max_speed_mps"),
        "reaction_distance_m": task.params.get("reaction_distance_m"),
        "flock_range_m": task.params.get("flock_range_m"),
        "status": "error",
        "error": error,
        "wall_s": 0.0,
    }
