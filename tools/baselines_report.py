"""The planner comparison of issue #15 from a sweep of scenarios/grids/baselines.toml.

    .venv/bin/python tools/baselines_report.py out/baselines [--figure PATH] [--per-setup]

Reads ``OUT/sweep.json`` and ``OUT/runs.csv`` (``swarm-agent sweep`` output) and prints a
Markdown table per planner and row (the ca setups with measured GPS and xbee loss, the
same with ideal information, the crowd setups): runs, pairs under the safety distance per
run (mean, and the share of runs with any), closest approach (the least over runs, and
the mean of each run's least), the share of runs where every UAV reached its goal,
deadlocks (runs some UAV had not finished by the duration limit), mission time against
the ideal (per UAV d/v + v/a, its path at cruise speed plus the time to reach it, from
the setup's scenario file) and against ORCA's on the same setups. Writes the figure
(default ``OUT/baselines.png``): those numbers as bars per row and planner.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_agent.analysis.stats import mean_ci
from swarm_agent.config.scenario import load_scenario
from swarm_agent.experiments.sweep import read_runs

PLANNERS = ("force-torque", "orca", "potential-field")


def _row_of(setup: Mapping[str, Any]) -> str:
    group = str(setup["group"])
    if group == "crowd":
        return "crowd"
    return "ca, ideal" if group.endswith("-ideal") else "ca, measured"


ROWS = ("ca, measured", "ca, ideal", "crowd")


def _ideal_times(out: Path, setup: Mapping[str, Any]) -> dict[int, float]:
    """Per UAV id, d/v + v/a on the scenario the setup flew."""
    derived = out / "scenarios" / f"{setup['name']}.toml"
    scenario = load_scenario(derived if derived.exists() else Path(setup["scenario"]))
    times = {}
    for u in scenario.uavs:
        p = scenario.params_for(u)
        points = [u.start, *u.goals]
        d = sum(math.dist(a, b) for a, b in itertools.pairwise(points))
        times[u.id] = d / p.max_speed_mps + p.max_speed_mps / p.max_accel_mps2
    return times


def collect(
    out: Path, seeds: int | None = None
) -> tuple[dict[tuple[str, str], dict[str, Any]], list[dict[str, Any]]]:
    """Per (row, planner) the aggregated numbers, and per setup its own; only the first
    ``seeds`` seeds of every setup when given (so that every setup counts the same runs)."""
    sweep = json.loads((out / "sweep.json").read_text())
    setups = {s["name"]: s for s in sweep["setups"]}
    first = int(sweep.get("seed_base", 0))
    runs = [
        r
        for r in read_runs(out / "runs.csv")
        if r["status"] == "ok" and (seeds is None or first <= int(r["seed"]) < first + seeds)
    ]
    by_setup: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by_setup.setdefault(r["setup"], []).append(r)
    per_setup: list[dict[str, Any]] = []
    for name, rs in by_setup.items():
        s = setups[name]
        planner = s["overrides"].get("planner", "force-torque")
        ideal = _ideal_times(out, s)
        ratios = [
            u["mission_time_s"] / ideal[u["id"]]
            for r in rs
            for u in r["uavs_json"]
            if u["reached_goal"] and u["mission_time_s"] is not None
        ]
        base = name.removesuffix(f"_{planner}_ideal").removesuffix(f"_{planner}")
        per_setup.append(
            {
                "setup": name,
                "base": base + ("_ideal" if name.endswith("_ideal") else ""),
                "row": _row_of(s),
                "planner": planner,
                "runs": len(rs),
                "pairs": [int(r["safety_violations"]) for r in rs],
                "closest": [r["min_distance_other_m"] for r in rs],
                "finished": [bool(r["all_reached"]) for r in rs],
                "ratio": ratios,
                "time": mean_ci(r["mission_time_mean_s"] for r in rs if r["all_reached"]).mean,
            }
        )
    agg: dict[tuple[str, str], dict[str, Any]] = {}
    for row in ROWS:
        for planner in PLANNERS:
            mine = [p for p in per_setup if p["row"] == row and p["planner"] == planner]
            if not mine:
                continue
            pairs = [x for p in mine for x in p["pairs"]]
            closest = [x for p in mine for x in p["closest"] if x is not None]
            finished = [x for p in mine for x in p["finished"]]
            vs_orca = []
            for p in mine:
                o = next(
                    (q for q in per_setup if q["base"] == p["base"] and q["planner"] == "orca"),
                    None,
                )
                if o is not None and p["time"] is not None and o["time"] is not None:
                    vs_orca.append(p["time"] / o["time"])
            agg[(row, planner)] = {
                "setups": len(mine),
                "runs": len(pairs),
                "pairs": mean_ci(pairs),
                "runs_with_pairs": sum(1 for x in pairs if x > 0) / len(pairs),
                "closest_min": min(closest) if closest else None,
                "closest": mean_ci(closest),
                "finished": sum(finished) / len(finished),
                "deadlocks": sum(1 for x in finished if not x),
                "ratio": mean_ci(x for p in mine for x in p["ratio"]),
                "vs_orca": mean_ci(vs_orca),
            }
    return agg, per_setup


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "—" if x is None else format(x, fmt)


def table(agg: Mapping[tuple[str, str], Mapping[str, Any]]) -> str:
    lines = [
        "| row | planner | runs | pairs < safety / run | runs with a pair | closest (least / mean) "
        "| every goal reached | deadlocks | time / ideal | time / ORCA's |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (row, planner), a in agg.items():
        lines.append(
            f"| {row} | {planner} | {a['runs']} ({a['setups']} setups) "
            f"| {_f(a['pairs'].mean)} ± {_f(a['pairs'].half_width)} "
            f"| {a['runs_with_pairs']:.0%} "
            f"| {_f(a['closest_min'])} / {_f(a['closest'].mean)} m "
            f"| {a['finished']:.0%} | {a['deadlocks']} "
            f"| {_f(a['ratio'].mean)} | {_f(a['vs_orca'].mean, '.3f')} |"
        )
    return "\n".join(lines)


def per_setup_table(per_setup: Sequence[Mapping[str, Any]]) -> str:
    lines = [
        "| setup | planner | runs | pairs / run | closest (least) | every goal | time / ideal |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for p in sorted(per_setup, key=lambda p: (ROWS.index(p["row"]), p["base"], p["planner"])):
        closest = [x for x in p["closest"] if x is not None]
        lines.append(
            f"| {p['base']} | {p['planner']} | {p['runs']} "
            f"| {sum(p['pairs']) / p['runs']:.2f} | {_f(min(closest) if closest else None)} "
            f"| {sum(p['finished']) / p['runs']:.0%} | {_f(mean_ci(p['ratio']).mean)} |"
        )
    return "\n".join(lines)


def figure(agg: Mapping[tuple[str, str], Mapping[str, Any]], path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 3.4))
    FigureCanvasAgg(fig)
    panels = [
        (
            "pairs under the safety distance per run",
            lambda a: (a["pairs"].mean, a["pairs"].half_width),
        ),
        (
            "closest approach, mean of runs (m)",
            lambda a: (a["closest"].mean, a["closest"].half_width),
        ),
        ("runs with every goal reached (%)", lambda a: (100 * a["finished"], None)),
        ("mission time / ideal", lambda a: (a["ratio"].mean, a["ratio"].half_width)),
    ]
    colours = {"force-torque": "tab:blue", "orca": "tab:orange", "potential-field": "tab:green"}
    rows = [r for r in ROWS if any((r, p) in agg for p in PLANNERS)]
    width = 0.8 / len(PLANNERS)
    for k, (title, get) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        for j, planner in enumerate(PLANNERS):
            xs, ys, es = [], [], []
            for i, row in enumerate(rows):
                a = agg.get((row, planner))
                if a is None:
                    continue
                y, e = get(a)
                if y is None:
                    continue
                xs.append(i + (j - 1) * width)
                ys.append(y)
                es.append(0.0 if e is None else e)
            ax.bar(xs, ys, width, yerr=es, color=colours[planner], label=planner, capsize=2)
        if k == 1:
            ax.axhline(5.0, color="red", lw=0.8, ls="--")
        ax.set_xticks(range(len(rows)), rows, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=8)
        if k == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the sweep's output directory")
    parser.add_argument("--figure", type=Path, default=None, help="default OUT/baselines.png")
    parser.add_argument("--per-setup", action="store_true", help="also one row per setup")
    parser.add_argument("--seeds", type=int, default=None, help="only the first N seeds")
    args = parser.parse_args(argv)
    if not (args.out / "runs.csv").exists() or not (args.out / "sweep.json").exists():
        print(f"{args.out}: no runs.csv/sweep.json (run swarm-agent sweep first)", file=sys.stderr)
        return 2
    agg, per_setup = collect(args.out, args.seeds)
    print(table(agg))
    if args.per_setup:
        print()
        print(per_setup_table(per_setup))
    fig = figure(agg, args.figure or args.out / "baselines.png")
    print(f"\nfigure: {fig}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
