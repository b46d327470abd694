"""Print the README's chapter-5 side-by-side tables from a sweep's ``summary.json``.

    .venv/bin/swarm-agent sweep scenarios/grids/chapter5.toml --repeat 30 --jobs 2 --out out/ch5
    .venv/bin/python tools/ch5_tables.py out/ch5/summary.json

Prints three Markdown tables (collision avoidance ca2/ca3/ca4; flocking fl2/fl3;
flocks with avoidance fca-a/b/c) in the README's layout: mean ± 95 % Student-t
half-width over the runs, violations as the share of runs with any. The
"dissertation" column is filled from SEED below (SPEC §9), so that a re-run after a
change of the planner reproduces the whole section, not only its numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

#: The dissertation's numbers next to the setup they belong to (SPEC §9).
SEED: dict[str, str] = {
    "ca2_v2_r10": "min distance 9.6 m (sim), 7.8 m (experiment); both turn right",
    "ca3_v2_r10": "min distances larger than ca2",
    "ca4_v2_r10": "min distances larger than ca3",
    "fl2_v2_f5": "never below 2 m; offset mostly negative, ≤ 1.5 m; std 0.5–1.5 m",
    "fl3_v2_f5": "never below 2 m; offset mostly negative, ≤ 1.5 m; std 0.5–1.5 m",
    "fca-a_v2_r10_f5": "single ≥ 7 m from the flock, flock ≥ 2 m inside",
    "fca-b_v2_r10_f5": "single ≥ 9 m, flock ≥ 2.91 m",
    "fca-c_v2_r10_f5": "between flocks ≥ 7.5 m, inside ≥ 2 m",
}
#: Ideal mission times d/v + v/a as SPEC §9 prints them, by group and speed.
IDEAL: dict[str, dict[float, str]] = {
    "ca2": {1.0: "40.44", 2.0: "20.86", 3.0: "14.64"},
    "ca3": {1.0: "20.44", 2.0: "10.865", 3.0: "7.99"},
    "ca4": {1.0: "28.72", 2.0: "15.005", 3.0: "10.75"},
}


def _ci(stat: dict[str, Any] | None, digits: int) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    half = stat.get("ci")
    if half is None:
        return f"{stat['mean']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} ± {half:.{digits}f}"


def _worst(stat: dict[str, Any] | None, closest: float | None, digits: int) -> str:
    """Mean ± half-width, and the worst run's (smallest) value beside it."""
    text = _ci(stat, digits)
    return text if closest is None else f"{text} (worst {closest:.{digits}f})"


def _share(x: float | None) -> str:
    return "—" if x is None else f"{round(100.0 * x)}%"


def _num(x: Any) -> str:
    return f"{float(x):g}"


def tables(setups: list[dict[str, Any]]) -> str:
    ca = [s for s in setups if s["group"] in ("ca2", "ca3", "ca4")]
    fl = [s for s in setups if s["group"] in ("fl2", "fl3")]
    fca = [s for s in setups if s["group"].startswith("fca")]
    out = [
        "| setup | v | d_reaction | mission time (s) | ideal | min distance (m), worst run "
        "| violations | dissertation |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in ca:
        p = s["params"]
        v = float(p["max_speed_mps"])
        out.append(
            f"| {s['group']} | {_num(v)} | {_num(p['reaction_distance_m'])} "
            f"| {_ci(s['mission_time_s'], 1)} | {IDEAL.get(s['group'], {}).get(v, '')} "
            f"| {_worst(s['min_distance_m'], s.get('closest_m'), 2)} "
            f"| {_share(s['violation_share'])} "
            f"| {SEED.get(s['setup'], '')} |"
        )
    out += [
        "",
        "| setup | v | flock range | mission time (s) | min distance in flock (m), worst run "
        "| flock offset mean (m) | offset std (m) | violations (< 2 m) | dissertation |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in fl:
        p = s["params"]
        out.append(
            f"| {s['group']} | {_num(p['max_speed_mps'])} | {_num(p['flock_range_m'])} "
            f"| {_ci(s['mission_time_s'], 1)} "
            f"| {_worst(s['min_distance_flock_m'], s.get('closest_m'), 2)} "
            f"| {_ci(s['flock_offset_mean_m'], 2)} | {_ci(s['flock_offset_std_m'], 2)} "
            f"| {_share(s['violation_share'])} | {SEED.get(s['setup'], '')} |"
        )
    out += [
        "",
        "| setup | v | mission time (s) "
        "| min distance single↔flock / between flocks (m), worst run | inside flocks (m) "
        "| flock offset mean / std (m) | violations | dissertation |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in fca:
        p = s["params"]
        out.append(
            f"| {s['setup']} | {_num(p['max_speed_mps'])} | {_ci(s['mission_time_s'], 1)} "
            f"| {_worst(s['min_distance_other_m'], s.get('closest_other_m'), 2)} "
            f"| {_ci(s['min_distance_flock_m'], 2)} "
            f"| {_ci(s['flock_offset_mean_m'], 2)} / {_ci(s['flock_offset_std_m'], 2)} "
            f"| {_share(s['violation_share'])} | {SEED.get(s['setup'], '')} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("summary", type=Path, help="a sweep's summary.json")
    args = ap.parse_args()
    try:
        setups = json.loads(args.summary.read_text())["setups"]
    except (OSError, ValueError, KeyError) as exc:
        sys.exit(f"{args.summary}: not a sweep summary.json ({exc})")
    print(tables(setups))


if __name__ == "__main__":
    main()
