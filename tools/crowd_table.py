"""Print the README's crowd table (issue 11) from a sweep's ``summary.json``.

    .venv/bin/swarm-agent sweep scenarios/grids/crowds.toml --repeat 30 --jobs 2 --out out/crowds
    .venv/bin/python tools/crowd_table.py out/crowds/summary.json

One Markdown row per scenario: runs, pairs under the safety distance per run over every
instant both UAVs are airborne (mean and the worst run), flock members under the minimum
flock distance, the closest approach of two UAVs of different flocks over all runs, the
share of runs in which every UAV reached its goal, the mission time against the ideal
``d/v + v/a`` (mean over the UAVs of a run, then over runs; and the worst UAV of any run),
and the radio channel's busy share.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def _mean(stat: dict[str, Any] | None, digits: int) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    return f"{stat['mean']:.{digits}f}"


def _num(x: float | None, digits: int, unit: str = "") -> str:
    return "—" if x is None else f"{x:.{digits}f}{unit}"


def table(setups: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | runs | pairs < 5 m per run (worst run) | flock pairs < 2 m per run | "
        "closest (m) | every UAV arrived | time / ideal (worst UAV) | channel busy |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    rows = []
    for s in setups:
        name = Path(s["scenario"]).stem
        pairs = s.get("airborne_pairs_per_run")
        worst = s.get("airborne_pairs_max")
        share = s.get("all_reached_share")
        busy = s.get("channel_busy_share") or {}
        rows.append(
            f"| {name} | {s['runs']} | {_mean(pairs, 2)} ({worst if worst is not None else '—'}) | "
            f"{_mean(s.get('flock_pairs_per_run'), 2)} | "
            f"{_num(s.get('airborne_closest_other_m'), 2)} | "
            f"{'—' if share is None else f'{round(100 * share)} %'} | "
            f"{_mean(s.get('time_ratio'), 2)} ({_num(s.get('time_ratio_max'), 2)}) | "
            f"{_num(None if busy.get('mean') is None else 100 * busy['mean'], 1, ' %')} |"
        )
    return head + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("summary", type=Path, help="summary.json of a crowds sweep")
    args = ap.parse_args(argv)
    try:
        data = json.loads(args.summary.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        print(f"{args.summary}: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(table(data["setups"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
