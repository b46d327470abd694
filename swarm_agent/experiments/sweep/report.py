"""The summary of a sweep: per-setup statistics, ``summary.csv``/``summary.json`` and the
summary figures, rebuilt from ``runs.csv``."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_agent.analysis.stats import mean_ci
from swarm_agent.experiments.sweep.grid import (
    SETUP_PARAMS,
    GridError,
    GroupStyle,
    Setup,
    default_group_style,
)
from swarm_agent.experiments.sweep.runlog import atomic_write, read_runs

# --------------------------------------------------------------------------- summary


def _ci(values: Iterable[float | None]) -> dict[str, float | int | None]:
    return mean_ci(values).to_dict()


def _known(values: Iterable[float | None]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def _min(values: Iterable[float | None]) -> float | None:
    xs = _known(values)
    return min(xs) if xs else None


def _max(values: Iterable[float | None]) -> float | None:
    xs = _known(values)
    return max(xs) if xs else None


def summarise(
    rows: Sequence[Mapping[str, Any]], setups: Sequence[Setup] = ()
) -> list[dict[str, Any]]:
    """Per-setup statistics of the ok rows (setups in ``setups`` order, then the others)."""
    by_setup: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_setup.setdefault(r["setup"], []).append(r)
    info = {s.name: s for s in setups}
    order = [s.name for s in setups if s.name in by_setup] + [n for n in by_setup if n not in info]
    out = []
    for name in order:
        all_rows = by_setup[name]
        ok = [r for r in all_rows if r["status"] == "ok"]
        first = all_rows[0]
        s = info.get(name)
        params = dict(s.params) if s else {}
        for key in ("max_speed_mps", "reaction_distance_m", "flock_range_m"):
            if key not in params and first.get(key) is not None:
                params[key] = first[key]
        finished = [r for r in ok if r["all_reached"]]
        per_uav: dict[int, dict[str, list[float | None]]] = {}
        for r in ok:
            for u in r["uavs_json"]:
                d = per_uav.setdefault(int(u["id"]), {"t": [], "d": []})
                d["t"].append(u.get("mission_time_s"))
                d["d"].append(u.get("min_distance_m"))
        n_ok = len(ok)
        out.append(
            {
                "setup": name,
                "group": s.group if s else first["group"],
                "scenario": s.scenario_ref if s else first["scenario"],
                "params": params,
                "has_flocks": s.has_flocks if s else any(r["flocks_json"] for r in ok),
                "runs": n_ok,
                "errors": len(all_rows) - n_ok,
                "mission_time_s": _ci(r["mission_time_mean_s"] for r in finished),
                "min_distance_m": _ci(r["min_distance_m"] for r in ok),
                "min_distance_other_m": _ci(r["min_distance_other_m"] for r in ok),
                "min_distance_flock_m": _ci(r["min_distance_flock_m"] for r in ok),
                "flock_offset_mean_m": _ci(r["flock_offset_mean_m"] for r in ok),
                "flock_offset_std_m": _ci(r["flock_offset_std_m"] for r in ok),
                "violation_share": _share_with(ok, "safety_violations"),
                "unfinished_share": (n_ok - len(finished)) / n_ok if n_ok else None,
                "all_reached_share": len(finished) / n_ok if n_ok else None,
                "safety_pairs_per_run": _ci(r["safety_pairs"] for r in ok),
                "flock_pairs_per_run": _ci(r["flock_pairs"] for r in ok),
                "safety_pairs_max": _max(r["safety_pairs"] for r in ok),
                "closest_m": _min(r["min_distance_m"] for r in ok),
                "closest_other_m": _min(r["min_distance_other_m"] for r in ok),
                "time_ratio": _ci(r["time_ratio_mean"] for r in ok),
                "time_ratio_max": _max(r["time_ratio_max"] for r in ok),
                "airborne_pairs_per_run": _ci(r["airborne_pairs"] for r in ok),
                "airborne_pairs_max": _max(r["airborne_pairs"] for r in ok),
                "airborne_violation_share": _share_with(ok, "airborne_pairs"),
                "airborne_closest_m": _min(r["airborne_min_m"] for r in ok),
                "airborne_closest_other_m": _min(r["airborne_min_other_m"] for r in ok),
                "channel_busy_share": _ci(r["channel_busy_share"] for r in ok),
                "lost_collision_share": _ci(r["lost_collision_share"] for r in ok),
                "per_uav": [
                    {"id": uid, "mission_time_s": _ci(v["t"]), "min_distance_m": _ci(v["d"])}
                    for uid, v in sorted(per_uav.items())
                ],
            }
        )
    return out


def _share_with(rows: Sequence[Mapping[str, Any]], count: str) -> float | None:
    """Share of ``rows`` whose ``count`` column is above 0 (None without rows)."""
    return sum(1 for r in rows if (r[count] or 0) > 0) / len(rows) if rows else None


_SUMMARY_STATS = (
    "mission_time_s",
    "min_distance_m",
    "min_distance_other_m",
    "min_distance_flock_m",
    "flock_offset_mean_m",
    "flock_offset_std_m",
    "safety_pairs_per_run",
    "flock_pairs_per_run",
    "time_ratio",
    "channel_busy_share",
    "lost_collision_share",
    "airborne_pairs_per_run",
)
#: Single numbers per setup in summary.csv, after the statistics.
_SUMMARY_VALUES = (
    "violation_share",
    "unfinished_share",
    "all_reached_share",
    "safety_pairs_max",
    "closest_m",
    "closest_other_m",
    "time_ratio_max",
    "airborne_pairs_max",
    "airborne_violation_share",
    "airborne_closest_m",
    "airborne_closest_other_m",
)


def _summary_csv(summary: Sequence[Mapping[str, Any]]) -> str:
    cols = ["setup", "group", "scenario", *SETUP_PARAMS[:3], "runs", "errors"]
    for stat in _SUMMARY_STATS:
        cols += [f"{stat}_mean", f"{stat}_ci", f"{stat}_n"]
    cols += list(_SUMMARY_VALUES)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for s in summary:
        cells: list[Any] = [s["setup"], s["group"], s["scenario"]]
        cells += [s["params"].get(k) for k in SETUP_PARAMS[:3]]
        cells += [s["runs"], s["errors"]]
        for stat in _SUMMARY_STATS:
            cells += [s[stat]["mean"], s[stat]["ci"], s[stat]["n"]]
        cells += [s[k] for k in _SUMMARY_VALUES]
        w.writerow(["" if c is None else (repr(c) if isinstance(c, float) else c) for c in cells])
    return buf.getvalue()


def write_report(out_dir: str | Path) -> list[dict[str, Any]]:
    """Rebuild summary.csv, summary.json and the summary figures from OUT/runs.csv."""
    out = Path(out_dir)
    runs_csv = out / "runs.csv"
    if not runs_csv.exists():
        raise GridError(f"{out}: no runs.csv (not a sweep output directory?)")
    rows = read_runs(runs_csv)
    setups: list[Setup] = []
    styles: dict[str, GroupStyle] = {}
    meta_path = out / "sweep.json"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            setups = [Setup.from_dict(d) for d in meta.get("setups", [])]
            styles = {g["name"]: GroupStyle(**g) for g in meta.get("groups", [])}
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise GridError(f"{meta_path}: unreadable: {exc}") from None
    summary = summarise(rows, setups)
    for s in summary:
        if s["group"] not in styles:
            members = [
                Setup(
                    x["setup"],
                    x["group"],
                    Path(x["scenario"]),
                    x["scenario"],
                    params=x["params"],
                    has_flocks=x["has_flocks"],
                )
                for x in summary
                if x["group"] == s["group"]
            ]
            styles[s["group"]] = default_group_style(s["group"], members)
    atomic_write(out / "summary.csv", _summary_csv(summary))
    atomic_write(
        out / "summary.json", json.dumps({"setups": summary}, indent=2, allow_nan=False) + "\n"
    )
    from swarm_agent.analysis.figures import render_summary

    for old in out.glob("fig_*.png"):
        old.unlink()
    render_summary(out, summary, styles)
    return summary
