"""Flight report: ``trajectory.csv``, ``metrics.json`` and the figures of a real (or
simulated) flight, rebuilt from the agents' JSON-lines logs.

More in docs/modules.md."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from swarm_agent.analysis.metrics import UavOutcome, UavSpec, compute_metrics, write_metrics
from swarm_agent.analysis.trajectory import MAX_GAP_S, Trajectory, resample, write_csv
from swarm_agent.core.params import BEHAVIOUR_KEYS, BehaviourParams

__all__ = [
    "FlightReport",
    "FlightReportError",
    "UavLog",
    "build_trajectory",
    "find_logs",
    "flight_metrics",
    "is_flight_folder",
    "read_uav_log",
    "write_flight_report",
]

FloatArray = npt.NDArray[np.float64]

#: Sample period of the rebuilt trajectory (10 Hz, as the simulator).
PERIOD_S = 0.1
#: Marks a metrics.json written by this module (never overwrite another one).
SOURCE = "logs"


class FlightReportError(ValueError):
    """The folder or a log in it cannot be turned into a report (the message says why)."""


@dataclass
class UavLog:
    """The last session of one agent's log, times on the common wall-clock base."""

    uav_id: int
    path: Path
    flock: int
    params: BehaviourParams
    goals: list[tuple[float, float]]
    time_s: FloatArray
    """Telemetry times (wall clock, s), increasing."""
    ned: FloatArray
    """(K, 3) telemetry positions north, east, down."""
    vel: FloatArray
    """(K, 3) telemetry velocities."""
    transition_s: FloatArray
    """Times of the state records (and of the session start), increasing."""
    transition_states: list[str]
    """State after each of ``transition_s``."""
    end_s: float
    """Time of the session's last record."""
    reached_goals: int
    mission_time_s: float | None
    final_state: str | None
    """``agent_stop``'s final state; None without an ``agent_stop`` record."""
    alarm_reason: str | None
    radio: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    goal_blocked_s: float | None = None
    """When the agent first reported its goal blocked (``goal_blocked``), wall-aligned."""

    @property
    def start_s(self) -> float:
        return float(self.transition_s[0])

    @property
    def reached_goal(self) -> bool:
        return self.reached_goals >= len(self.goals)


@dataclass
class FlightReport:
    """What ``write_flight_report`` produced."""

    out_dir: Path
    metrics: dict[str, Any]
    trajectory: Trajectory
    paths: list[Path]
    warnings: list[str]


# --------------------------------------------------------------------------- reading


def find_logs(folder: Path) -> list[Path]:
    """The ``*.jsonl`` files under ``folder`` (any depth, hidden folders skipped), sorted."""
    return sorted(
        p
        for p in folder.rglob("*.jsonl")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    )


def is_flight_folder(folder: Path) -> bool:
    """True when ``folder`` holds agent logs (``*.jsonl``)."""
    return bool(find_logs(folder))


def _records(path: Path, warnings: list[str]) -> list[dict[str, Any]]:
    """The JSON objects of a log; unreadable lines are skipped with one warning."""
    out: list[dict[str, Any]] = []
    bad: list[int] = []
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise FlightReportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    for no, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            bad.append(no)
            continue
        if isinstance(rec, dict):
            out.append(rec)
        else:
            bad.append(no)
    if bad:
        where = ", ".join(map(str, bad[:5])) + (" …" if len(bad) > 5 else "")
        warnings.append(f"{path}: skipped {len(bad)} unreadable line(s) ({where})")
    return out


def _num(rec: Mapping[str, Any], key: str, path: Path) -> float:
    v = rec.get(key)
    if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
        raise FlightReportError(
            f"{path}: {rec.get('event', '?')} record has no valid {key!r}: {v!r}"
        )
    return float(v)


def _vec3(rec: Mapping[str, Any], key: str, path: Path) -> list[float] | None:
    v = rec.get(key)
    if (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    ):
        return [float(x) for x in v]
    return None


def _params(raw: Any, path: Path) -> BehaviourParams:
    if not isinstance(raw, dict):
        raise FlightReportError(f"{path}: agent_start record has no 'params' table")
    known = {k: raw[k] for k in BEHAVIOUR_KEYS if k in raw}
    try:
        return BehaviourParams(**known)
    except (TypeError, ValueError) as exc:
        raise FlightReportError(f"{path}: agent_start params: {exc}") from None


def read_uav_log(path: Path, clock_offset_s: float = 0.0) -> UavLog:
    """Read the last session of one agent's log; raises FlightReportError on bad logs."""
    warnings: list[str] = []
    records = _records(path, warnings)
    starts = [i for i, r in enumerate(records) if r.get("event") == "agent_start"]
    if not starts:
        raise FlightReportError(f"{path}: no agent_start record (not an agent log?)")
    if len(starts) > 1:
        warnings.append(
            f"{path}: {len(starts)} agent sessions in the file; only the last one is used"
        )
    session = records[starts[-1] :]
    start = session[0]
    uav = start.get("uav")
    if not isinstance(uav, int) or isinstance(uav, bool):
        raise FlightReportError(f"{path}: agent_start record has no integer 'uav'")
    flock = start.get("flock", 0)
    if not isinstance(flock, int) or isinstance(flock, bool):
        raise FlightReportError(f"{path}: agent_start record: 'flock' must be an integer")
    params = _params(start.get("params"), path)
    raw_goals: Any = start.get("goals")
    try:
        goals = [(float(g[0]), float(g[1])) for g in raw_goals]
    except (TypeError, ValueError, IndexError):
        raise FlightReportError(f"{path}: agent_start record has no valid 'goals'") from None
    if not goals:
        raise FlightReportError(f"{path}: agent_start record lists no goals")

    # One offset per session maps the monotonic clock onto the wall clock.
    t_all: list[float] = []
    diffs: list[float] = []
    for r in session:
        t, ts = r.get("t"), r.get("ts")
        if isinstance(t, int | float) and isinstance(ts, int | float):
            t_all.append(float(t))
            diffs.append(float(ts) - float(t))
    offset = float(np.median(diffs)) - clock_offset_s
    t0 = _num(start, "t", path) + offset

    times: list[float] = []
    ned: list[list[float]] = []
    vel: list[list[float]] = []
    tr_t: list[float] = [t0]
    tr_s: list[str] = [str(start.get("state", "IDLE"))]
    reached = 0
    at_goal_time: float | None = None
    stop: dict[str, Any] | None = None
    goal_blocked: float | None = None
    unordered = 0
    for r in session[1:]:
        ev = r.get("event")
        if ev == "telemetry":
            p, v = _vec3(r, "ned", path), _vec3(r, "vel", path)
            t = r.get("t")
            if p is None or not isinstance(t, int | float):
                continue
            tt = float(t) + offset
            if times and tt <= times[-1]:
                unordered += 1
                continue
            times.append(tt)
            ned.append(p)
            vel.append(v if v is not None else [math.nan] * 3)
        elif ev in ("state", "alarm") and isinstance(r.get("new"), str):
            tt = _num(r, "t", path) + offset
            tr_t.append(max(tt, tr_t[-1]))
            tr_s.append(r["new"])
            gi = r.get("goal_index")
            if isinstance(gi, int) and not isinstance(gi, bool):
                reached = max(reached, gi)
            if r["new"] == "AT_GOAL" and isinstance(r.get("mission_time_s"), int | float):
                at_goal_time = float(r["mission_time_s"])
        elif ev == "agent_stop":
            stop = r
        elif ev == "goal_blocked" and goal_blocked is None:
            goal_blocked = _num(r, "t", path) + offset
    if unordered:
        warnings.append(f"{path}: skipped {unordered} telemetry record(s) out of time order")
    if not times:
        warnings.append(f"{path}: no telemetry records")
    mission_time = at_goal_time
    if stop is not None and isinstance(stop.get("mission_time_s"), int | float):
        mission_time = float(stop["mission_time_s"])
    if stop is None:
        warnings.append(f"{path}: no agent_stop record (agent killed or still running)")
    radio = stop.get("radio") if stop is not None else None
    return UavLog(
        uav_id=uav,
        path=path,
        flock=flock,
        params=params,
        goals=goals,
        time_s=np.asarray(times, dtype=float),
        ned=np.asarray(ned, dtype=float).reshape(-1, 3),
        vel=np.asarray(vel, dtype=float).reshape(-1, 3),
        transition_s=np.asarray(tr_t, dtype=float),
        transition_states=tr_s,
        end_s=max(t_all) + offset if t_all else t0,
        reached_goals=reached,
        mission_time_s=mission_time,
        final_state=str(stop["final_state"]) if stop and "final_state" in stop else None,
        alarm_reason=stop.get("alarm_reason") if stop is not None else None,
        radio=radio if isinstance(radio, dict) else {},
        warnings=warnings,
        goal_blocked_s=goal_blocked,
    )


def _clock_offsets(folder: Path, warnings: list[str]) -> dict[Path, float]:
    """Per log file, the host's clock offset recorded in ``fleet.json`` (if any)."""
    manifest = folder / "fleet.json"
    if not manifest.is_file():
        return {}
    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
        hosts = doc.get("hosts", [])
    except (OSError, json.JSONDecodeError, AttributeError) as exc:
        warnings.append(f"{manifest}: unreadable, clock offsets ignored: {exc}")
        return {}
    out: dict[Path, float] = {}
    for h in hosts if isinstance(hosts, list) else []:
        if not isinstance(h, dict):
            continue
        off, log = h.get("clock_offset_s"), h.get("log")
        if isinstance(off, int | float) and isinstance(log, str):
            out[(folder / log).resolve()] = float(off)
    return out


def _flight_name(folder: Path) -> str:
    manifest = folder / "fleet.json"
    if manifest.is_file():
        try:
            src = json.loads(manifest.read_text(encoding="utf-8")).get("fleet")
            if isinstance(src, str) and src:
                return Path(src).stem
        except (OSError, json.JSONDecodeError, AttributeError):
            pass
    folder = folder.resolve()
    return folder.parent.name if folder.name == "logs" and folder.parent.name else folder.name


def load_logs(folder: Path, warnings: list[str]) -> list[UavLog]:
    """Every agent log under ``folder``, one per UAV, ordered by UAV id."""
    paths = find_logs(folder)
    if not paths:
        raise FlightReportError(f"{folder}: no *.jsonl agent logs")
    offsets = _clock_offsets(folder, warnings)
    logs: dict[int, UavLog] = {}
    for p in paths:
        try:
            log = read_uav_log(p, offsets.get(p.resolve(), 0.0))
        except FlightReportError as exc:
            if len(paths) == 1:
                raise
            warnings.append(f"skipped: {exc}")
            continue
        warnings.extend(log.warnings)
        if log.uav_id in logs:
            raise FlightReportError(
                f"UAV {log.uav_id} has two logs: {logs[log.uav_id].path} and {p}"
            )
        logs[log.uav_id] = log
    if not logs:
        raise FlightReportError(f"{folder}: none of the *.jsonl files is an agent log")
    return [logs[u] for u in sorted(logs)]


# --------------------------------------------------------------------------- resampling


def build_trajectory(
    logs: Sequence[UavLog], *, period_s: float = PERIOD_S, max_gap_s: float = MAX_GAP_S
) -> tuple[Trajectory, float]:
    """Resample the logs' telemetry onto common instants; returns (trajectory, epoch).

    ``t_s`` of the trajectory is wall-clock time minus ``epoch`` (the first record of
    any UAV, rounded down to ``period_s``).
    """
    if not logs:
        raise FlightReportError("no UAV logs to build a trajectory from")
    epoch = math.floor(min(log.start_s for log in logs) / period_s) * period_s
    with_telem = [log for log in logs if len(log.time_s)]
    if not with_telem:
        raise FlightReportError("no telemetry records in any log: nothing to plot")
    first = min(float(log.time_s[0]) for log in with_telem) - epoch
    last = max(float(log.time_s[-1]) for log in with_telem) - epoch
    k0, k1 = math.ceil(first / period_s - 1e-6), math.floor(last / period_s + 1e-6)
    t_rel = np.arange(k0, k1 + 1, dtype=float) * period_s
    t_rel = np.round(t_rel, 6)
    n = len(logs)
    cols = {c: np.full((len(t_rel), n), np.nan) for c in ("n", "e", "d", "vn", "ve")}
    state_names: list[str] = []
    index: dict[str, int] = {}
    codes = np.zeros((len(t_rel), n), dtype=np.int16)

    def code(name: str) -> int:
        if name not in index:
            index[name] = len(state_names)
            state_names.append(name)
        return index[name]

    for k, log in enumerate(logs):
        values = np.column_stack((log.ned, log.vel[:, :2]))
        at = resample(t_rel, log.time_s - epoch, values, max_gap_s=max_gap_s)
        for j, c in enumerate(("n", "e", "d", "vn", "ve")):
            cols[c][:, k] = at[:, j]
        tr = log.transition_s - epoch
        idx = np.searchsorted(tr, t_rel + 1e-9, side="right") - 1
        covered = (idx >= 0) & (t_rel <= log.end_s - epoch + 1e-9)
        lut = np.array([code(s) for s in log.transition_states], dtype=np.int16)
        codes[:, k] = lut[np.clip(idx, 0, None)]
        if not covered.all():
            codes[~covered, k] = code("")
    traj = Trajectory.from_columns(t_rel, [log.uav_id for log in logs], cols, codes, state_names)
    return traj, epoch


# --------------------------------------------------------------------------- metrics


def flight_metrics(
    logs: Sequence[UavLog], traj: Trajectory, *, name: str, epoch: float
) -> dict[str, Any]:
    """``metrics.json`` of a flight: the simulator's metrics plus what the logs tell."""
    specs = [UavSpec.from_params(log.uav_id, log.flock, log.params) for log in logs]
    outcomes = [
        UavOutcome(
            id=log.uav_id,
            reached_goal=log.reached_goal,
            mission_time_s=log.mission_time_s if log.reached_goal else None,
        )
        for log in logs
    ]
    m = compute_metrics(traj, specs, outcomes, scenario=name, seed=0)
    m["seed"] = None  # a flight has no seed
    m["source"] = SOURCE
    m["epoch_s"] = epoch
    m["duration_s"] = round(float(traj.t_s[-1]) if len(traj.t_s) else 0.0, 3)
    m["final_states"] = {str(log.uav_id): log.final_state for log in logs}
    m["incomplete"] = [log.uav_id for log in logs if log.final_state is None]
    m["alarms"] = {str(log.uav_id): log.alarm_reason for log in logs if log.alarm_reason}
    m["goal_blocked"] = {
        str(log.uav_id): round(log.goal_blocked_s - epoch, 3)
        for log in logs
        if log.goal_blocked_s is not None
    }
    rejected: dict[str, int] = {}
    for log in logs:
        for k, v in (log.radio.get("rejected") or {}).items():
            if isinstance(v, int) and v:
                rejected[k] = rejected.get(k, 0) + v
    m["radio"] = {
        "frames_sent": sum(int(log.radio.get("frames_sent", 0) or 0) for log in logs),
        "frames_received": sum(int(log.radio.get("frames_received", 0) or 0) for log in logs),
        "rejected": rejected,
    }
    return m


def write_flight_report(
    folder: str | Path,
    out_dir: str | Path | None = None,
    *,
    figures: bool = True,
    replay: bool = False,
) -> FlightReport:
    """Read the logs under ``folder``; write trajectory.csv, metrics.json, figures.

    ``out_dir`` defaults to ``folder``. An existing ``metrics.json`` there that this
    module did not write (a simulator run's) is never overwritten.
    """
    src = Path(folder)
    if not src.is_dir():
        raise FlightReportError(f"{src}: not a directory")
    out = Path(out_dir) if out_dir is not None else src
    if out.exists() and not out.is_dir():
        raise FlightReportError(f"{out}: exists and is not a directory")
    existing = out / "metrics.json"
    if existing.is_file():
        try:
            mine = json.loads(existing.read_text(encoding="utf-8")).get("source") == SOURCE
        except (OSError, json.JSONDecodeError, AttributeError):
            mine = False
        if not mine:
            raise FlightReportError(
                f"{existing} exists and is not a flight report's (a simulator run?): "
                "choose another output directory"
            )
    warnings: list[str] = []
    logs = load_logs(src, warnings)
    traj, epoch = build_trajectory(logs)
    metrics = flight_metrics(logs, traj, name=_flight_name(src), epoch=epoch)
    metrics["logs"] = {str(log.uav_id): _rel(log.path, src) for log in logs}
    metrics["warnings"] = warnings
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_csv(out / "trajectory.csv", traj), write_metrics(existing, metrics)]
    if figures:
        from swarm_agent.analysis.figures import render_run

        goals = {log.uav_id: list(log.goals) for log in logs}
        paths += render_run(out, traj, metrics, logs[0].params, goals=goals)
    if replay:
        from swarm_agent.analysis.replay import write_replay

        goals = {log.uav_id: list(log.goals) for log in logs}
        paths.append(write_replay(out / "replay.html", traj, metrics, logs[0].params, goals))
    return FlightReport(out, metrics, traj, paths, warnings)


def _rel(path: Path, base: Path) -> str:
    try:
        return str(path.relative_to(base))
    except ValueError:
        return str(path)
