"""Sweeps on a real Dask cluster: a ``dask scheduler`` and ``dask worker`` processes
started here (and stopped at the end), flying real simulator runs. A small grid gives
the same rows and summary as the process pool; killing a worker mid-sweep still gives
every run exactly once; a bad address is refused with exit 2 before anything runs."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from swarm_agent.cli import main
from swarm_agent.experiments.sweep import SweepResult, load_grid, read_runs, run_sweep

pytest.importorskip("distributed")

BIN = Path(sys.executable).parent
SCENARIO = """\
name = "{name}"
duration_limit_s = 100
[defaults]
max_speed_mps = {v}
reaction_distance_m = 10.0
safety_distance_m = 5.0
[world]
gps = "measured"
packet_loss = "xbee"
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[30.0, 0.0]]
[[uav]]
id = 2
start = [30.0, 0.0]
goals = [[0.0, 0.0]]
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _grid(tmp: Path) -> Path:
    for v in (2, 3):
        (tmp / f"head_on_v{v}.toml").write_text(SCENARIO.format(name=f"head_on_v{v}", v=v))
    grid = tmp / "grid.toml"
    grid.write_text('name = "cluster"\n[[setup]]\nscenarios = ["head_on_v*.toml"]\n')
    return grid


def _start(argv: list[str]) -> subprocess.Popen[bytes]:
    # Own session, so that a kill takes the worker's whole process tree.
    return subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def _wait_for_workers(address: str, n: int, limit_s: float = 90.0) -> None:
    from distributed import Client

    deadline = time.monotonic() + limit_s
    while True:
        try:
            with Client(address, timeout=5) as client:
                client.wait_for_workers(n, timeout=max(1.0, deadline - time.monotonic()))
                return
        except (OSError, TimeoutError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


@pytest.fixture
def cluster() -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = ["--no-dashboard"]
    scheduler = _start(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), *common]
    )
    workers = [
        _start(
            [
                str(BIN / "dask"),
                "worker",
                address,
                "--nworkers",
                "1",
                "--nthreads",
                "1",
                "--name",
                f"w{k}",
                *common,
            ]
        )
        for k in range(2)
    ]
    try:
        _wait_for_workers(address, 2)
        yield address, workers
    finally:
        for proc in [*workers, scheduler]:
            _stop(proc)


def _rows(out: Path) -> list[dict[str, Any]]:
    rows = read_runs(out / "runs.csv")
    for r in rows:
        r.pop("wall_s")
    return sorted(rows, key=lambda r: (r["setup"], r["seed"]))


def _summary(out: Path) -> Any:
    data = json.loads((out / "summary.json").read_text())

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if "wall" not in k}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(data)


def test_a_grid_on_a_dask_cluster_matches_the_process_pool(
    cluster: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    address, _ = cluster
    grid = load_grid(_grid(tmp_path))
    pool = run_sweep(grid, tmp_path / "pool", repeat=3, jobs=2, progress=False)
    dask = run_sweep(grid, tmp_path / "dask", repeat=3, progress=False, cluster=address, batch=2)
    assert (pool.ran, pool.failed) == (6, 0)
    assert (dask.ran, dask.failed) == (6, 0)
    assert _rows(tmp_path / "dask") == _rows(tmp_path / "pool")
    assert _summary(tmp_path / "dask") == _summary(tmp_path / "pool")
    # Resumed on the cluster: nothing left to run.
    again = run_sweep(grid, tmp_path / "dask", repeat=3, progress=False, cluster=address)
    assert (again.ran, again.skipped) == (0, 6)


def test_a_worker_killed_mid_sweep_loses_no_run_and_repeats_none(
    cluster: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    address, workers = cluster
    grid = load_grid(_grid(tmp_path))
    out = tmp_path / "dask"
    result: list[SweepResult] = []
    sweep = threading.Thread(
        target=lambda: result.append(
            run_sweep(grid, out, repeat=6, progress=False, cluster=address, batch=1)
        )
    )
    sweep.start()
    deadline = time.monotonic() + 120
    while not (out / "runs.csv").exists() or len(read_runs(out / "runs.csv")) < 1:
        assert time.monotonic() < deadline, "no run finished"
        time.sleep(0.05)
    done_before_kill = len(read_runs(out / "runs.csv"))
    _stop(workers[0])
    sweep.join(timeout=300)
    assert not sweep.is_alive()
    assert done_before_kill < 12, "the sweep ended before the kill: nothing was tested"
    rows = read_runs(out / "runs.csv")
    keys = [(r["setup"], r["seed"]) for r in rows]
    assert sorted(keys) == sorted({(s, k) for s in ("head_on_v2", "head_on_v3") for k in range(6)})
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert (result[0].ran, result[0].failed) == (12, 0)


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("tcp://127.0.0.1:{free}", "no Dask scheduler answered"),
        ("127.0.0.1:8786", "expected tcp://HOST:PORT"),
    ],
)
def test_a_bad_cluster_address_is_refused_before_anything_runs(
    address: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = _grid(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(grid), "--out", str(out), "--no-progress"]
    argv += ["--cluster", address.format(free=free_port()), "--cluster-timeout", "2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()
