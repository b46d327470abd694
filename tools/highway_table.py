"""Print the README's dynamic-flock table (issue 19) from a sweep run with ``--keep-runs``.

    swarm-agent sweep scenarios/grids/highway.toml --repeat 30 --jobs 2 --keep-runs \
        --out out/highway
    .venv/bin/python tools/highway_table.py out/highway

Reads every ``OUT/runs/<setup>/seed_<n>/metrics.json`` and prints one Markdown row per
setup: runs; pairs under their limit over every airborne instant per run (mean and worst
run; a pair flying together in a dynamic flock is held to the minimum flock distance,
every other pair to the safety distance); the closest approach of pairs not flying
together and of pairs flying together; the share of runs in which every UAV arrived;
the mission time against each UAV's ideal (d/v + v/a, i.e. flying alone on an empty sky;
mean over UAVs and runs, and the worst UAV); and the time spent in a dynamic flock (mean
share of the mission time, and the share of UAVs that ever joined).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import kept_runs
from kept_runs import fmt, mean


def rows(out: Path) -> list[dict[str, Any]]:
    result = []
    for setup, _, runs in kept_runs.setups(out):
        pairs = [int(m["airborne"]["safety_violations"]) for m in runs]
        apart = [m["airborne"]["min_distance_other_m"] for m in runs]
        close = [m["airborne"].get("min_distance_flock_m") for m in runs]
        ratios: list[float] = []
        flock_share: list[float] = []
        joined = 0
        n_uavs = 0
        for m in runs:
            dyn = m.get("dynamic_flocks") or {}
            times = dyn.get("flock_time_s", {})
            for u in m["uavs"]:
                n_uavs += 1
                t = u["mission_time_s"]
                if t is not None and u.get("ideal_time_s"):
                    ratios.append(t / u["ideal_time_s"])
                ft = float(times.get(str(u["id"]), 0.0))
                joined += ft > 0.0
                if t:
                    flock_share.append(ft / t)
        result.append(
            {
                "setup": setup.name,
                "runs": len(runs),
                "pairs_mean": mean([float(p) for p in pairs]),
                "pairs_worst": max(pairs),
                "apart_min_m": min((x for x in apart if x is not None), default=None),
                "close_min_m": min((x for x in close if x is not None), default=None),
                "reached_share": sum(bool(m["all_reached"]) for m in runs) / len(runs),
                "ratio_mean": mean(ratios),
                "ratio_worst": max(ratios) if ratios else None,
                "flock_share": mean(flock_share),
                "joined_share": joined / n_uavs if n_uavs else 0.0,
            }
        )
    return result


def table(rs: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | flocking | runs | pairs under limit per run (worst run) "
        "| closest, not flying together (m) | closest, flying together (m) "
        "| every UAV arrived | time / alone (worst UAV) | time in a flock | UAVs that joined |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for r in rs:
        name, _, variant = r["setup"].rpartition("_")
        lines.append(
            f"| {name} | {variant} | {r['runs']} | {fmt(r['pairs_mean'], 2)} ({r['pairs_worst']}) "
            f"| {fmt(r['apart_min_m'], 2)} | {fmt(r['close_min_m'], 2)} "
            f"| {100 * r['reached_share']:.0f} % "
            f"| {fmt(r['ratio_mean'], 3)} ({fmt(r['ratio_worst'], 2)}) "
            f"| {fmt(None if r['flock_share'] is None else 100 * r['flock_share'], 0)} % "
            f"| {100 * r['joined_share']:.0f} % |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the sweep's --out directory (with --keep-runs)")
    args = parser.parse_args(argv)
    if not (args.out / "runs").is_dir():
        print(f"{args.out}: no runs/ (sweep with --keep-runs)", file=sys.stderr)
        return 2
    sys.stdout.write(table(rows(args.out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
