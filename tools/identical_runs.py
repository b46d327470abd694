"""Digest a fixed set of simulated runs, to show a refactoring left behaviour unchanged.

    .venv/bin/python tools/identical_runs.py --out before.json     # on the old tree
    .venv/bin/python tools/identical_runs.py --compare before.json # on the new tree

Flies chapter-5 setups (ca2/ca3/ca4/fl2/fca at measured GPS and XBee loss) at a few
seeds, one crowd, one fault scenario and one shared-channel scenario through the
simulator and writes, per run, a SHA-256 of its ``metrics.json`` and of its
trajectory's columns. Any difference in any number of any run changes a digest.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: (scenario file under scenarios/, seeds)
RUNS: list[tuple[str, tuple[int, ...]]] = [
    ("ca2/ca2_v2_r10.toml", (0, 1, 2)),
    ("ca2/ca2_v3_r5.toml", (0,)),
    ("ca3/ca3_v2_r10.toml", (0, 1, 2)),
    ("ca4/ca4_v2_r10.toml", (0, 1, 2)),
    ("ca4/ca4_v1_r5.toml", (0,)),
    ("fl2/fl2_v2_f5.toml", (0, 1, 2)),
    ("fca/fca-a_v2_r10_f5.toml", (0, 1)),
    ("fca/fca-c_v2_r10_f5.toml", (0, 1)),
    ("crowds/circle16_r40.toml", (0,)),
    ("faults/stale_telemetry.toml", (0,)),
    ("faults/loss30.toml", (0,)),
]


def _simulate(path: Path, seed: int) -> tuple[dict[str, Any], Any]:
    """One run's metrics and trajectory, wherever the runner lives in this tree."""
    for name in ("swarm_agent.experiments.runner", "swarm_agent.sim.runner"):
        try:
            runner = importlib.import_module(name)
            break
        except ModuleNotFoundError:
            continue
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.sim.vloop import run_virtual

    run = run_virtual(runner.simulate(load_scenario(path), seed))
    return run.metrics, run.trajectory


def _traj_digest(traj: Any) -> str:
    h = hashlib.sha256()
    h.update(repr(traj.uav_ids).encode())
    h.update(repr(traj.state_names).encode())
    h.update(np.ascontiguousarray(traj.state_codes, dtype=np.int64).tobytes())
    cols = ["t_s", "north_m", "east_m", "down_m", "vn_mps", "ve_mps"]
    arrays = [getattr(traj, c) for c in cols] + [traj.extra[k] for k in sorted(traj.extra)]
    for name, col in zip(cols + sorted(traj.extra), arrays, strict=True):
        h.update(name.encode())
        h.update(np.ascontiguousarray(col, dtype=np.float64).tobytes())
    return h.hexdigest()


def digests() -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for rel, seeds in RUNS:
        for seed in seeds:
            t0 = time.perf_counter()
            metrics, traj = _simulate(ROOT / "scenarios" / rel, seed)
            text = json.dumps(metrics, sort_keys=True, default=str)
            out[f"{rel}#{seed}"] = {
                "metrics": hashlib.sha256(text.encode()).hexdigest(),
                "trajectory": _traj_digest(traj),
                "min_distance_m": metrics.get("min_distance_m"),
            }
            print(f"{rel} seed {seed}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write the digests here")
    ap.add_argument("--compare", type=Path, help="compare with a digest file; exit 1 on change")
    args = ap.parse_args(argv)
    now = digests()
    if args.out:
        args.out.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
    if args.compare:
        before = json.loads(args.compare.read_text())
        changed = [k for k in sorted(set(before) | set(now)) if before.get(k) != now.get(k)]
        for k in changed:
            print(f"CHANGED {k}: {before.get(k)} -> {now.get(k)}")
        print(f"{len(now) - len(changed)}/{len(set(before) | set(now))} runs identical")
        return 1 if changed else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
