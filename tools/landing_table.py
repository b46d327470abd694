"""Print the README's shared-landing table (issue 19) from a sweep run with ``--keep-runs``.

    swarm-agent sweep scenarios/grids/landing.toml --repeat 30 --jobs 2 --keep-runs \
        --out out/landing
    .venv/bin/python tools/landing_table.py out/landing

Reads every ``OUT/runs/<setup>/seed_<n>/metrics.json`` (``landing_areas``, issue 19) and
prints one Markdown row per setup: runs; pairs of the landing area under the safety
distance while both airborne and one of them arrived (hovering over its goal or pad, or
landing), per run (mean, and the worst run); the closest such approach over all runs;
pairs under their limit over every airborne instant (``airborne``: 5 m, flock members
2 m; all runs together); the share of runs in which every UAV touched down; the landing
time (first arrival to last touch-down; mean and worst run); the mission time (START to
arrival, mean over a run's UAVs then over runs, and the worst UAV of any run); and where
they came down (``trajectory.csv``, each UAV's last sample): pairs of the area on the
ground closer than the safety distance, per run, and the closest two.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
from pathlib import Path
from typing import Any

import kept_runs
from kept_runs import fmt, mean


def _ground(run: Path, members: list[int]) -> list[tuple[float, float]]:
    """Where each of ``members`` ended (its last trajectory sample), north/east."""
    last: dict[int, tuple[float, float]] = {}
    with (run / "trajectory.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            last[int(r["uav"])] = (float(r["north_m"]), float(r["east_m"]))
    return [last[u] for u in members if u in last]


def rows(out: Path, safety_m: float = 5.0) -> list[dict[str, Any]]:
    result = []
    for setup, files, runs in kept_runs.setups(out):
        ground_pairs: list[int] = []
        ground_min: list[float] = []
        for f, m in zip(files, runs, strict=True):
            n = 0
            for a in m.get("landing_areas") or []:
                spots = _ground(f.parent, a["uavs"])
                ds = [math.dist(p, q) for p, q in itertools.combinations(spots, 2)]
                n += sum(d < safety_m for d in ds)
                ground_min += ds
            ground_pairs.append(n)
        pairs: list[int] = []
        closest: list[float] = []
        landed = 0
        land_t: list[float] = []
        air_pairs = 0
        mission: list[float] = []
        worst_uav: list[float] = []
        for m in runs:
            areas = m.get("landing_areas") or []
            pairs.append(sum(a["pairs_under_safety"] for a in areas))
            closest += [a["min_distance_m"] for a in areas if a["min_distance_m"] is not None]
            landed += all(a["all_landed"] for a in areas) and bool(areas)
            if m.get("landing_time_s") is not None:
                land_t.append(float(m["landing_time_s"]))
            air_pairs += int(m["airborne"]["safety_violations"])
            times = [u["mission_time_s"] for u in m["uavs"] if u["mission_time_s"] is not None]
            if times:
                mission.append(math.fsum(times) / len(times))
                worst_uav.append(max(times))
        result.append(
            {
                "setup": setup.name,
                "runs": len(runs),
                "pairs_mean": mean([float(p) for p in pairs]),
                "pairs_worst": max(pairs),
                "closest_m": min(closest) if closest else None,
                "airborne_pairs": air_pairs,
                "landed_share": landed / len(runs),
                "landing_mean_s": mean(land_t),
                "landing_worst_s": max(land_t) if land_t else None,
                "landing_runs": len(land_t),
                "mission_mean_s": mean(mission),
                "mission_worst_s": max(worst_uav) if worst_uav else None,
                "ground_pairs_mean": mean([float(p) for p in ground_pairs]),
                "ground_pairs_worst": max(ground_pairs),
                "ground_min_m": min(ground_min) if ground_min else None,
            }
        )
    return result


def table(rs: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | landing | runs | pairs < 5 m landing, per run (worst run) | closest (m) "
        "| airborne pairs under limit (all runs) | every UAV landed | landing time s "
        "(worst) | mission time s (worst UAV) | on the ground < 5 m, per run (worst) "
        "| closest on the ground (m) |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for r in rs:
        name, _, variant = r["setup"].rpartition("_")
        lines.append(
            f"| {name} | {variant} | {r['runs']} | {fmt(r['pairs_mean'], 2)} ({r['pairs_worst']}) "
            f"| {fmt(r['closest_m'], 2)} | {r['airborne_pairs']} | {100 * r['landed_share']:.0f} % "
            f"| {fmt(r['landing_mean_s'], 1)} ({fmt(r['landing_worst_s'], 1)}) "
            f"| {fmt(r['mission_mean_s'], 1)} ({fmt(r['mission_worst_s'], 1)}) "
            f"| {fmt(r['ground_pairs_mean'], 2)} ({r['ground_pairs_worst']}) "
            f"| {fmt(r['ground_min_m'], 2)} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the sweep's output directory (--keep-runs)")
    args = parser.parse_args(argv)
    if not (args.out / "runs").is_dir():
        print(f"{args.out}/runs: missing (sweep with --keep-runs)", file=sys.stderr)
        return 1
    sys.stdout.write(table(rows(args.out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
