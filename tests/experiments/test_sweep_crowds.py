"""Sweep columns for crowds (issue 11): pairs per run, closest, all reached, time ratio."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest

from swarm_agent.core.params import BehaviourParams
from swarm_agent.experiments.runner import ideal_time_s
from swarm_agent.experiments.sweep import RUN_COLUMNS, metrics_to_row, read_runs, summarise


def metrics(violations: list[str], times: list[float | None], lost: int = 0) -> dict[str, Any]:
    return {
        "all_reached": all(t is not None for t in times),
        "min_distance_m": 3.0,
        "min_distance_other_m": 3.0,
        "min_distance_flock_m": None,
        "safety_violations": len(violations),
        "violations": [{"uavs": [1, 2], "kind": k} for k in violations],
        "uavs": [
            {"id": k + 1, "reached_goal": t is not None, "mission_time_s": t, "ideal_time_s": 10.0}
            for k, t in enumerate(times)
        ],
        "flocks": [],
        "radio": {"delivered": 90, "lost_collision": lost, "channel_busy_share": 0.2},
    }


def test_the_row_counts_pairs_by_kind_and_the_time_against_the_ideal() -> None:
    row = metrics_to_row(metrics(["safety", "safety", "flock"], [12.0, 30.0], lost=10))
    assert row["safety_pairs"] == 2
    assert row["flock_pairs"] == 1
    assert row["time_ratio_mean"] == pytest.approx(2.1)
    assert row["time_ratio_max"] == pytest.approx(3.0)
    assert row["channel_busy_share"] == 0.2
    assert row["lost_collision_share"] == pytest.approx(0.1)


def test_the_summary_reports_the_crowd_columns() -> None:
    rows = []
    for seed, (v, t) in enumerate([(["safety"], [11.0, None]), ([], [12.0, 14.0])]):
        row = {"setup": "s", "group": "g", "scenario": "x", "seed": seed, "status": "ok"}
        row.update(metrics_to_row(metrics(v, t)))
        row["min_distance_m"] = row["min_distance_other_m"] = 2.0 + seed
        rows.append(row)
    (s,) = summarise(rows)
    assert s["all_reached_share"] == 0.5
    assert s["safety_pairs_per_run"]["mean"] == 0.5
    assert s["safety_pairs_max"] == 1
    assert s["closest_m"] == 2.0
    assert s["time_ratio_max"] == pytest.approx(1.4)


def test_an_older_runs_csv_still_reads(tmp_path: Path) -> None:
    old = RUN_COLUMNS[: RUN_COLUMNS.index("flocks_json") + 1]
    path = tmp_path / "runs.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(old)
        w.writerow(["s", "g", "x", "0", "ok", "", "true"] + [""] * (len(old) - 9) + ["[]", "[]"])
    (row,) = read_runs(path)
    assert row["all_reached"] is True
    assert row["safety_pairs"] is None and row["time_ratio_mean"] is None


def test_ideal_time_is_d_over_v_plus_v_over_a() -> None:
    p = BehaviourParams(max_speed_mps=2.0)
    assert ideal_time_s((0.0, 0.0), [(40.0, 0.0)], p) == pytest.approx(20.0 + 2.0 / 2.29)
    assert ideal_time_s((0.0, 0.0), [(3.0, 4.0), (3.0, 0.0)], p) == pytest.approx(4.5 + 2 / 2.29)


def test_airborne_pairs_and_closest_are_recorded_and_summarised(tmp_path: Path) -> None:
    m = metrics([], [12.0, 14.0])
    m["airborne"] = {"safety_violations": 1, "min_distance_m": 4.2, "min_distance_other_m": 4.2}
    row = metrics_to_row(m)
    assert (row["airborne_pairs"], row["airborne_min_m"]) == (1, 4.2)
    full = {"setup": "s", "group": "g", "scenario": "x", "seed": 0, "status": "ok", **row}
    (s,) = summarise([full])
    assert s["airborne_pairs_max"] == 1 and s["airborne_closest_m"] == 4.2
    assert s["airborne_violation_share"] == 1.0
    # A runs.csv written before the airborne columns still reads.
    head = RUN_COLUMNS[: RUN_COLUMNS.index("lost_collision_share") + 1]
    path = tmp_path / "runs.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        cells = ["s", "g", "x", "0", "ok", "", "true"] + [""] * (len(head) - 7)
        cells[head.index("uavs_json")] = cells[head.index("flocks_json")] = "[]"
        w.writerow(cells)
    (old,) = read_runs(path)
    assert old["airborne_pairs"] is None and old["all_reached"] is True
