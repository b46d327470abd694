"""The run log ``runs.csv``: its columns, one run flown into one row, rows read back."""

from __future__ import annotations

import csv
import io
import json
import math
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm_agent.experiments.sweep.grid import GridError
from swarm_agent.files import atomic_write_text

#: run_scenario_file(path, seed, out_dir, figures) -> metrics dict (SPEC §10).
Runner = Callable[[Path, int, "Path | None", bool], Mapping[str, Any]]

#: Columns of runs.csv, in order.
RUN_COLUMNS: tuple[str, ...] = (
    "setup",
    "group",
    "scenario",
    "seed",
    "status",
    "error",
    "all_reached",
    "min_distance_m",
    "min_distance_other_m",
    "min_distance_flock_m",
    "safety_violations",
    "mission_time_mean_s",
    "mission_time_max_s",
    "path_length_mean_m",
    "flock_offset_mean_m",
    "flock_offset_std_m",
    "max_speed_mps",
    "reaction_distance_m",
    "flock_range_m",
    "wall_s",
    "uavs_json",
    "flocks_json",
    # Issue 11 (appended, so older runs.csv files still read, with these cells empty):
    "safety_pairs",
    "flock_pairs",
    "time_ratio_mean",
    "time_ratio_max",
    "channel_busy_share",
    "lost_collision_share",
    # Distances over every instant both UAVs are airborne (metrics.json "airborne").
    "airborne_pairs",
    "airborne_min_m",
    "airborne_min_other_m",
)
#: Columns older versions wrote (a runs.csv whose header is RUN_COLUMNS cut after one of
#: these reads, the rest empty).
_OLD_RUN_COLUMNS = RUN_COLUMNS[: RUN_COLUMNS.index("flocks_json") + 1]
_OLD_HEADER_ENDS = ("flocks_json", "lost_collision_share")
_FLOAT_COLUMNS = frozenset(
    {
        "min_distance_m",
        "min_distance_other_m",
        "min_distance_flock_m",
        "mission_time_mean_s",
        "mission_time_max_s",
        "path_length_mean_m",
        "flock_offset_mean_m",
        "flock_offset_std_m",
        "max_speed_mps",
        "reaction_distance_m",
        "flock_range_m",
        "wall_s",
        "time_ratio_mean",
        "time_ratio_max",
        "channel_busy_share",
        "lost_collision_share",
        "airborne_min_m",
        "airborne_min_other_m",
    }
)
_INT_COLUMNS = frozenset(
    {"seed", "safety_violations", "safety_pairs", "flock_pairs", "airborne_pairs"}
)
_BOOL_COLUMNS = frozenset({"all_reached"})
_JSON_COLUMNS = frozenset({"uavs_json", "flocks_json"})
# --------------------------------------------------------------------------- files


def atomic_write(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def _encode(column: str, value: Any) -> str:
    if column in _JSON_COLUMNS:
        return json.dumps(value if value is not None else [], separators=(",", ":"))
    if value is None:
        return ""
    if column in _BOOL_COLUMNS:
        return "true" if value else "false"
    if column in _FLOAT_COLUMNS:
        return repr(float(value))
    return str(value)


def _decode(column: str, text: str) -> Any:
    if column in _JSON_COLUMNS:
        return json.loads(text) if text else []
    if text == "":
        return None
    if column in _BOOL_COLUMNS:
        return text == "true"
    if column in _FLOAT_COLUMNS:
        return float(text)
    if column in _INT_COLUMNS:
        return int(text)
    return text


def csv_line(row: Mapping[str, Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_encode(c, row.get(c)) for c in RUN_COLUMNS])
    return buf.getvalue()


def read_runs(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a runs.csv, typed (a torn last line is ignored)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # an interrupted append: drop the partial row
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    old_format = (
        bool(header)
        and header[-1] in _OLD_HEADER_ENDS
        and tuple(header) == (RUN_COLUMNS[: len(header)])
    )
    if tuple(header) != RUN_COLUMNS and not old_format:
        raise GridError(
            f"{path}: columns {header} differ from this version's {list(RUN_COLUMNS)}; "
            "use a new output directory"
        )
    rows = []
    for lineno, cells in enumerate(reader, start=2):
        if old_format and len(cells) == len(header):
            cells = cells + [""] * (len(RUN_COLUMNS) - len(cells))
        if len(cells) != len(RUN_COLUMNS):
            raise GridError(f"{path}:{lineno}: expected {len(RUN_COLUMNS)} cells, got {len(cells)}")
        try:
            rows.append({c: _decode(c, v) for c, v in zip(RUN_COLUMNS, cells, strict=True)})
        except (ValueError, json.JSONDecodeError) as exc:
            raise GridError(f"{path}:{lineno}: bad value: {exc}") from None
    return rows


def csv_header() -> str:
    return ",".join(RUN_COLUMNS) + "\n"


# --------------------------------------------------------------------------- running


def default_runner(
    path: Path, seed: int, out_dir: Path | None = None, figures: bool = False
) -> Mapping[str, Any]:
    """The built-in simulator's single-run entry point (imported on first use)."""
    from swarm_agent.experiments.runner import run_scenario_file

    result: Mapping[str, Any] = run_scenario_file(path, seed, out_dir=out_dir, figures=figures)
    return result


def _mean(values: Iterable[float | None]) -> float | None:
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return math.fsum(xs) / len(xs) if xs else None


def metrics_to_row(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metric cells of a runs.csv row from a metrics.json document."""
    uavs = list(metrics.get("uavs", []))
    flocks = list(metrics.get("flocks", []))
    times = [u.get("mission_time_s") for u in uavs]
    finite_times = [float(t) for t in times if t is not None]
    ratios = [
        float(u["mission_time_s"]) / float(u["ideal_time_s"])
        for u in uavs
        if u.get("mission_time_s") is not None and u.get("ideal_time_s")
    ]
    kinds = [v.get("kind") for v in metrics.get("violations", [])]
    radio = metrics.get("radio") or {}
    copies = (radio.get("delivered") or 0) + (radio.get("lost_collision") or 0)
    air = metrics.get("airborne") or {}
    return {
        "airborne_pairs": air.get("safety_violations"),
        "airborne_min_m": air.get("min_distance_m"),
        "airborne_min_other_m": air.get("min_distance_other_m"),
        "safety_pairs": sum(1 for k in kinds if k == "safety"),
        "flock_pairs": sum(1 for k in kinds if k == "flock"),
        "time_ratio_mean": _mean(ratios),
        "time_ratio_max": max(ratios) if ratios else None,
        "channel_busy_share": radio.get("channel_busy_share"),
        "lost_collision_share": (
            radio["lost_collision"] / copies if "lost_collision" in radio and copies else None
        ),
        "all_reached": bool(metrics["all_reached"]),
        "min_distance_m": metrics.get("min_distance_m"),
        "min_distance_other_m": metrics.get("min_distance_other_m"),
        "min_distance_flock_m": metrics.get("min_distance_flock_m"),
        "safety_violations": int(metrics.get("safety_violations", 0)),
        "mission_time_mean_s": _mean(finite_times),
        "mission_time_max_s": max(finite_times) if finite_times else None,
        "path_length_mean_m": _mean(u.get("path_length_m") for u in uavs),
        "flock_offset_mean_m": _mean(f.get("offset_mean_m") for f in flocks),
        "flock_offset_std_m": _mean(f.get("offset_std_m") for f in flocks),
        "uavs_json": [
            {
                "id": u["id"],
                "reached_goal": bool(u.get("reached_goal")),
                "mission_time_s": u.get("mission_time_s"),
                "min_distance_m": u.get("min_distance_m"),
            }
            for u in uavs
        ],
        "flocks_json": [
            {
                "flock": f["flock"],
                "members": list(f.get("members", [])),
                "offset_mean_m": f.get("offset_mean_m"),
                "offset_std_m": f.get("offset_std_m"),
            }
            for f in flocks
        ],
    }


@dataclass(frozen=True)
class Task:
    setup: str
    group: str
    scenario_ref: str
    path: Path
    seed: int
    params: Mapping[str, float]
    run_dir: Path | None
    figures: bool
    runner: Runner


def execute(task: Task) -> dict[str, Any]:
    """Run one (setup, seed); never raises — a failure becomes a row with status error."""
    row: dict[str, Any] = {
        "setup": task.setup,
        "group": task.group,
        "scenario": task.scenario_ref,
        "seed": task.seed,
        "max_speed_mps": task.params.get("max_speed_mps"),
        "reaction_distance_m": task.params.get("reaction_distance_m"),
        "flock_range_m": task.params.get("flock_range_m"),
    }
    # Wall time of the worker is bookkeeping of the tool, not part of any simulation.
    start = time.perf_counter()
    try:
        if task.run_dir is not None:
            task.run_dir.mkdir(parents=True, exist_ok=True)
        metrics = task.runner(task.path, task.seed, task.run_dir, task.figures)
        row.update(metrics_to_row(metrics))
        row["status"] = "ok"
    except Exception as exc:
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row.update(status="error", error=last[:500])
    row["wall_s"] = round(time.perf_counter() - start, 4)
    return row
