"""A flight reported from the ground: ``trajectory.csv``, ``metrics.json``, the figures
and ``replay.html`` rebuilt from a ``base watch --log`` file, without the UAVs' logs.

More in docs/modules.md."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from swarm_agent.analysis.flight_report import (
    FlightReport,
    FlightReportError,
    UavLog,
    build_trajectory,
    find_logs,
    flight_metrics,
)
from swarm_agent.analysis.metrics import write_metrics
from swarm_agent.analysis.trajectory import write_csv
from swarm_agent.core.params import BehaviourParams

#: ``metrics.json``'s ``source`` for a report from a watch log.
SOURCE = "watch"
#: No interpolation across more than this many comm periods without a message.
GAP_PERIODS = 3.5


def is_watch_log(path: Path) -> bool:
    """True when ``path``'s first record is a ``watch_start``."""
    try:
        with path.open(encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.strip():
                    rec = json.loads(line)
                    return isinstance(rec, dict) and rec.get("event") == "watch_start"
    except (OSError, json.JSONDecodeError):
        return False
    return False


def find_watch_logs(folder: Path) -> list[Path]:
    """The watch logs among the ``*.jsonl`` files under ``folder``."""
    return [p for p in find_logs(folder) if is_watch_log(p)]


def _records(path: Path, warnings: list[str]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    bad = 0
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise FlightReportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(rec, dict):
            out.append(rec)
        else:
            bad += 1
    if bad:
        warnings.append(f"{path}: skipped {bad} unreadable line(s)")
    return out


def _vec(rec: dict[str, Any], key: str, n: int) -> list[float] | None:
    v = rec.get(key)
    if isinstance(v, list) and len(v) == n and all(isinstance(x, int | float) for x in v):
        return [float(x) for x in v]
    return None


def read_watch_log(path: Path) -> tuple[list[UavLog], dict[str, Any], list[str]]:
    """The UAVs heard in the last session of a watch log, and that session's start record."""
    warnings: list[str] = []
    records = _records(path, warnings)
    starts = [i for i, r in enumerate(records) if r.get("event") == "watch_start"]
    if not starts:
        raise FlightReportError(f"{path}: no watch_start record (not a base watch log?)")
    if len(starts) > 1:
        warnings.append(f"{path}: {len(starts)} watch sessions in the file; only the last is used")
    session = records[starts[-1] :]
    start = session[0]
    params = BehaviourParams(
        safety_distance_m=float(start.get("safety_distance_m", 5.0)),
        min_flock_distance_m=float(start.get("min_flock_distance_m", 2.0)),
        comm_period_s=float(start.get("comm_period_s", 1.0)),
    )
    per_uav: dict[int, list[dict[str, Any]]] = {}
    for r in session:
        if r.get("event") != "flocam":
            continue
        uav, ts = r.get("uav"), r.get("ts")
        if not isinstance(uav, int) or not isinstance(ts, int | float) or not math.isfinite(ts):
            continue
        if _vec(r, "ned", 3) is None:
            continue
        per_uav.setdefault(uav, []).append(r)
    if not per_uav:
        raise FlightReportError(f"{path}: no UAV was heard (no flocam records)")
    logs = [_uav_log(path, uav, recs, params) for uav, recs in sorted(per_uav.items())]
    return logs, start, warnings


def _uav_log(path: Path, uav: int, recs: list[dict[str, Any]], params: BehaviourParams) -> UavLog:
    recs = sorted(recs, key=lambda r: float(r["ts"]))
    times = np.array([float(r["ts"]) for r in recs])
    ned = np.array([_vec(r, "ned", 3) for r in recs], dtype=float)
    vel = np.array([_vec(r, "vel", 3) or [math.nan] * 3 for r in recs], dtype=float)
    states = [str(r.get("state", "")) for r in recs]
    tr_t, tr_s = [float(times[0])], [states[0]]
    goals: list[tuple[float, float]] = []
    flying_s = 0.0
    for k, (t, s) in enumerate(zip(times, states, strict=True)):
        if s != tr_s[-1]:
            tr_t.append(float(t))
            tr_s.append(s)
        if s == "FLYING" and k + 1 < len(times):
            flying_s += float(times[k + 1] - t)
        g = _vec(recs[k], "goal", 2)
        if g is not None and (not goals or goals[-1] != (g[0], g[1])):
            goals.append((g[0], g[1]))
    reached = "AT_GOAL" in states
    flocks = [int(r.get("flock", 0) or 0) for r in recs]
    return UavLog(
        uav_id=uav,
        path=path,
        flock=max(set(flocks), key=flocks.count),
        params=params,
        goals=goals or [(float(ned[-1, 0]), float(ned[-1, 1]))],
        time_s=times,
        ned=ned,
        vel=vel,
        transition_s=np.asarray(tr_t, dtype=float),
        transition_states=tr_s,
        end_s=float(times[-1]),
        reached_goals=len(goals) if reached else max(0, len(goals) - 1),
        mission_time_s=flying_s if reached else None,
        final_state=states[-1],
        alarm_reason=_alarm_reason(recs) if "ALARM" in states else None,
        radio={"frames_received": len(recs)},
    )


def write_watch_report(
    log_path: Path, out_dir: Path, *, figures: bool = True, replay: bool = True
) -> FlightReport:
    """Read ``log_path``; write trajectory.csv, metrics.json, figures, replay.html."""
    existing = out_dir / "metrics.json"
    if existing.is_file():
        try:
            source = json.loads(existing.read_text(encoding="utf-8")).get("source")
        except (OSError, json.JSONDecodeError, AttributeError):
            source = None
        if source not in (SOURCE, "logs"):
            raise FlightReportError(
                f"{existing} exists and is not a flight report's (a simulator run?): "
                "choose another output directory"
            )
    logs, start, warnings = read_watch_log(log_path)
    period = logs[0].params.comm_period_s
    traj, epoch = build_trajectory(logs, max_gap_s=max(1.0, GAP_PERIODS * period))
    name = log_path.stem
    metrics = flight_metrics(logs, traj, name=name, epoch=epoch)
    metrics["source"] = SOURCE
    metrics["watch_log"] = str(log_path)
    metrics["origin"] = start.get("origin")
    metrics["warnings"] = warnings
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [write_csv(out_dir / "trajectory.csv", traj), write_metrics(existing, metrics)]
    goals = {log.uav_id: list(log.goals) for log in logs}
    if figures:
        from swarm_agent.analysis.figures import render_run

        paths += render_run(out_dir, traj, metrics, logs[0].params, goals=goals)
    if replay:
        from swarm_agent.analysis.replay import write_replay

        paths.append(write_replay(out_dir / "replay.html", traj, metrics, logs[0].params, goals))
    return FlightReport(out_dir, metrics, traj, paths, warnings)


def _alarm_reason(recs: list[dict[str, Any]]) -> str:
    """What the ground knows of an ALARM: the cause code the UAV broadcast."""
    causes = [str(r["alarm"]) for r in recs if r.get("state") == "ALARM" and r.get("alarm")]
    if not causes:
        return "ALARM heard (no cause on the radio)"
    return f"ALARM heard: {causes[-1]} (the full reason is in the UAV's log)"
